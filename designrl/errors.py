"""The exception types that the command line turns into one line on stderr."""


def first_line(error: BaseException) -> str:
    """The first line of an exception's message, or its type's name if it has none."""
    return (str(error).splitlines() or [type(error).__name__])[0]


class UsageError(ValueError):
    """Bad input from the user: a value that is not allowed, with what is allowed.

    Raised anywhere below the command line; `designrl.apps.cli` prints ``str(error)`` on one line
    and exits with code 2, so the message must name the bad value and the allowed ones.
    """


class ServiceError(RuntimeError):
    """A service the run depends on (the MLflow tracking server) stayed away too long.

    `designrl.apps.cli` prints it on one line and exits with code 1; the message must say what
    was kept (the checkpoint holding every unlogged metric) and how to continue.
    """


class Stopped(KeyboardInterrupt):
    """A run stopped by a signal after writing what it needs to go on (the message says how).

    An interruption to the tracking run (it ends KILLED); `designrl.apps.cli` prints the
    message on one line and exits with ``128 + signal number``, the shell's code for it.
    """

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.exit_code = 128 + signum
