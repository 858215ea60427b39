"""Algorithms that methods are built from, each in one place with its own tests.

Method plugins (``vprbench.methods``) compose these; nothing here registers anything, and no
module here imports a plugin.
"""
