"""The one exception type for bad user input.

Raise `PdtError` whenever a file, an argument or a setting given by the user cannot be used;
its message must name the file (or option) and the problem in one line. The CLI prints the
message alone and exits with status 1; any other exception is a bug in pdt.
"""


class PdtError(Exception):
    """Bad user input: a missing or unreadable file, an invalid value, an impossible request."""
