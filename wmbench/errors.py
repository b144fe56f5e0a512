"""The one exception type the CLI turns into a single stderr line and exit code 2."""


class WmbenchError(Exception):
    """A known, user-facing error (bad input, missing or corrupted artifact)."""
