"""The one exception type for bad input.

Every problem a user can fix (a corrupt file, a missing muscle, an impossible angle) is raised as
:class:`InputError`, carrying the offending file (or option) and a sentence saying what is wrong.
The CLI turns it into one line on stderr and exit code 2; a batch run records it and goes on.
"""

from __future__ import annotations

from os import PathLike


class InputError(ValueError):
    """Bad input: names the file (or option) and the problem.

    Parameters
    ----------
    source : str or path-like or None
        The file, folder or option the problem was found in.
    reason : str
        What is wrong, in words a user can act on.

    Examples
    --------
    >>> error = InputError("p1_60deg.csv", "the Times column does not increase")
    >>> str(error), error.source, isinstance(error, ValueError)
    ('p1_60deg.csv: the Times column does not increase', 'p1_60deg.csv', True)
    >>> str(InputError(None, "no recording gives a trial"))
    'no recording gives a trial'
    """

    def __init__(self, source: str | PathLike | None, reason: str):
        self.source = None if source is None else str(source)
        self.reason = reason
        super().__init__(f"{self.source}: {reason}" if self.source else reason)

    def __reduce__(self):
        """Rebuilt from its source and reason (an error raised on a Dask worker reaches the client
        whole: ``ValueError`` pickles its message alone, which this ``__init__`` cannot take)."""
        return type(self), (self.source, self.reason)


def check_option(name: str, value, allowed) -> None:
    """Raise :class:`InputError` unless ``value`` is one of ``allowed``.

    >>> check_option("method", "paper", ("paper", "standard"))
    >>> check_option("method", "fast", ("paper", "standard"))
    Traceback (most recent call last):
    ...
    synergysim.errors.InputError: method: allowed values are 'paper', 'standard', but got 'fast' instead
    """
    if value not in allowed:
        allowed_text = ", ".join(repr(a) for a in allowed)
        raise InputError(name, f"allowed values are {allowed_text}, but got {value!r} instead")
