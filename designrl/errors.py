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
