"""The one exception type that the command line turns into a one-line message and exit code 2."""


class UsageError(ValueError):
    """Bad input from the user: a value that is not allowed, with what is allowed.

    Raised anywhere below the command line; `designrl.cli` prints ``str(error)`` on one line
    and exits with code 2, so the message must name the bad value and the allowed ones.
    """
