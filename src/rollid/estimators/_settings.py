"""What the streaming estimators share about their settings and their state.

Settings are fixed at construction: filters and packed parameters are derived from them
once, so a setting changed later would be silently ignored; it is refused instead.  A
state is accepted only if it comes from ``initial_state()`` of an estimator like this one:
its exact shape and the layout tag, which changes whenever the layout does.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from ..record import InputError


class FrozenSettings:
    """Refuses to set an attribute once ``self._frozen`` is True (set it last in
    ``__init__``).  ``_noun`` names what to build instead in the message."""

    _noun = "estimator"
    #: Outputs of a chunk's last sample only (:meth:`_final_copy`).
    _final = False

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"{type(self).__name__}: settings are fixed at "
                                 f"construction, cannot set {name!r}; build a new "
                                 f"{self._noun}")
        object.__setattr__(self, name, value)

    def _final_copy(self) -> Any:
        """A copy whose ``process`` gives each output for the chunk's last sample only
        (the estimators' ``final_only``): the states are the same, bit for bit."""
        new = copy.copy(self)
        object.__setattr__(new, "_final", True)
        return new

    def _out_len(self, n: int) -> int:
        """Samples per output array of a ``process`` call over ``n`` input samples."""
        return 1 if self._final and n else n


def checked_state(state: Any, size: int, tag_slot: int, tag: float, where: str,
                  noun: str) -> np.ndarray:
    """``state`` as a float64 copy; :class:`~rollid.record.InputError` unless it has
    ``size`` entries and ``tag`` in ``tag_slot``."""
    st = np.array(state, dtype=np.float64, copy=True)
    if st.shape != (size,) or st[tag_slot] != tag:
        raise InputError(f"{where}: state of shape {st.shape} does not come from "
                         f"initial_state() of this {noun} (expected shape ({size},), "
                         f"layout tag {tag:g})")
    return st
