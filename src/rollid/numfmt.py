"""How a figure is written for people: one rounding for the CLI table and the HTML report.

The JSON keeps full precision; the table and the page write each figure with
:func:`fmt` and the significant digits of :data:`DIGITS` (by its JSON key), so the same
number reads the same everywhere.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["DIGITS", "fmt"]

#: Significant digits per JSON key (default 4).
DIGITS: dict[str, int] = {
    "k1": 5, "k2": 4, "k": 4, "f_n_Hz": 4, "damping_ratio": 3,
    "roll_gradient_deg_per_g": 4, "roll_gradient_deg_per_ms2": 4,
    "gain_1Hz_deg_per_g": 4, "phase_1Hz_deg": 4, "response_time_90_s": 3, "overshoot": 3,
    "roll_gradient_used_deg_per_g": 4, "settle_time_s": 3, "settle_k1_s": 3,
    "t_from_s": 4, "max_abs_e_phi_deg": 3, "max_abs_e_phi_pct": 3, "rms_e_phi_deg": 3,
    "max_abs_e_phidot_deg_s": 3, "c_e": 5, "d_e": 5, "ms_hr": 5, "h_r": 4,
}


def fmt(x: Any, key: str | None = None, *, digits: int | None = None,
        missing: str = "-") -> str:
    """``x`` to the significant digits of ``key`` (or ``digits``); ``missing`` for
    None/nan; booleans as yes/no; strings unchanged."""
    if x is None:
        return missing
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, str):
        return x
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(xf):
        return missing
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    d = digits if digits is not None else DIGITS.get(key or "", 4)
    return f"{xf:.{d}g}"
