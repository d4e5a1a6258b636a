"""The one exception type the CLI turns into a one-line message (no traceback)."""


class SnnCompileError(Exception):
    """A user-facing error: bad input file, unsupported module, violated hardware limit..."""
