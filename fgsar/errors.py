"""The project's one error type for bad input.

Everything a user can get wrong (a scenario file, a mission file, a command
line) raises :class:`FgsarError` with one line that names the file, the field
and what was expected. The CLI prints that line and exits non-zero.
"""


class FgsarError(ValueError):
    """Bad input: a message naming the file, the field and what was expected."""


def shown(value) -> str:
    """A value as a user reads it in an error message: numpy scalars as plain numbers or strings
    (numpy 2's repr says ``np.float64(9.99)``)."""
    item = getattr(value, "item", None)
    return repr(item() if callable(item) and getattr(value, "ndim", None) == 0 else value)
