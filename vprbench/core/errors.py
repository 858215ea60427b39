"""The one user-error type: shown as a single line by the CLI, never as a traceback."""


class UserError(Exception):
    """A mistake in what the user asked for or gave us (a path, an option, a file).

    The message says what was expected, what came, and what to do.
    """
