"""Errors that end a command with a one-line reason and a non-zero exit code."""


class CommandError(Exception):
    """Bad input or an unrecoverable condition; the message is shown to the user as is."""

    def __init__(self, message: str, exit_code: int = 2):
        super().__init__(message)
        self.exit_code = exit_code
