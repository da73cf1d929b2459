"""rollid: identify a vehicle's roll dynamics from lateral acceleration and roll rate.

The core (``model``, ``record``, ``result``, ``estimators``, ``identify``) is pure:
arrays in, values out, no I/O, no global state.  Outer layers (``io``, ``sim``,
``report``, ``cli``) depend on it, never the other way round.
"""

import importlib
from typing import Any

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


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
