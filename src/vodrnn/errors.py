"""Exceptions shared by the whole package."""


class InputError(ValueError):
    """Bad user input: a malformed or missing file, inconsistent data.

    The message names the file (and line, where there is one) and is meant to be
    shown to the user as is; the CLI prints it on one line and exits with code 2.
    """


def located(path: object, line: int | None, message: str) -> InputError:
    """Build an :class:`InputError` whose message starts with ``path:line:``."""
    where = f"{path}:{line}" if line is not None else f"{path}"
    return InputError(f"{where}: {message}")
