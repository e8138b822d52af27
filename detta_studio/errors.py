"""The one exception type for bad input; the CLI prints its message as one line, without a traceback."""


class DettaError(Exception):
    """A user-facing error: bad input, a missing file or topic, a port in use. The message names the file or field
    and says what is wrong, in one line."""
