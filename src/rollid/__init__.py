"""rollid: identify a vehicle's roll dynamics from lateral acceleration and roll rate.

The core (``model``, ``record``, ``result``, ``estimators``, ``identify``) is pure:
arrays in, values out, no I/O, no global state.  Outer layers (``io``, ``sim``,
``report``, ``cli``) depend on it, never the other way round.
"""

from ._lazy import lazy_names

#: Public name -> submodule, imported on first use (PEP 562): ``import rollid.record`` (the
#: CLI's error types, ``--help``, a refused input's exit 2) does not pay for numba and
#: scipy.optimize, which ``rollid.model`` needs.
_LAZY = {
    "G": "model", "RollModel": "model", "StepInfo": "model",
    "InputError": "record", "Record": "record",
    "ErrorFigures": "result", "Identification": "result", "MethodResult": "result",
}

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


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
