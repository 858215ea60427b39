"""What a method is: Method and MatchResult, the learned-method and external-input base classes,
sequence search.
"""
