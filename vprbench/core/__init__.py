"""The lowest floor: errors, configuration and options, the registry, formatting and safe file writing
(imports nothing else from vprbench).
"""
