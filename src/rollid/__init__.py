"""rollid: identify a vehicle's roll dynamics from lateral acceleration and roll rate.

The core (``model``, ``record``, ``result``, ``estimators``, ``identify``) is pure:
arrays in, values out, no I/O, no global state.  Outer layers (``io``, ``sim``,
``report``, ``cli``) depend on it, never the other way round.
"""

from .model import G, RollModel, StepInfo
from .record import InputError, Record
from .result import ErrorFigures, Identification, MethodResult

__all__ = [
    "G",
    "ErrorFigures",
    "Identification",
    "InputError",
    "MethodResult",
    "Record",
    "RollModel",
    "StepInfo",
]
__version__ = "0.1.0"
