"""Lazy public names for a package (PEP 562), written once for ``rollid`` and ``rollid.io``.

A package's ``__init__`` maps each public name to the submodule that defines it; the
submodule is imported on first use, so that ``--help``, a refused input or a reader that
needs no writer do not pay for numba, scipy or pandas.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any


def lazy_names(package: str, names: Mapping[str, str]
               ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: ``names`` maps a public name to the
    submodule (relative to ``package``) it is imported from; once imported, a name is
    kept in the package's namespace (later look-ups do not come here)."""

    def __getattr__(name: str) -> Any:
        if name in names:
            value = getattr(importlib.import_module(f"{package}.{names[name]}"), name)
            setattr(sys.modules[package], name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(names))

    return __getattr__, __dir__
