"""The command line: one module per command (vprbench/cli/<command>.py), shared helpers in _-prefixed
modules.
"""
