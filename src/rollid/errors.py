"""The one error type for bad input, below every other module.

:class:`InputError` is defined here, on the lowest floor, so that the ground floor
(``lti``, ``policy``, ``record``, ``model``) can refuse bad arguments with it without
importing one another; :mod:`rollid.record` re-exports it, and ``rollid.record.InputError``
is the name the rest of rollid and its users import.
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """Bad input, with the source and channel it concerns.

    A ``ValueError`` so that callers who only know the standard library can
    still catch it; the CLI turns it into a one-line message and exit status 2.
    """

    def __init__(self, problem: str, *, source: str | None = None, channel: str | None = None):
        self.problem = problem
        self.source = source
        self.channel = channel
        where = []
        if source:
            where.append(str(source))
        if channel:
            where.append(f"channel '{channel}'")
        super().__init__(": ".join([*where, problem]) if where else problem)
