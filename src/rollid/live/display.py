"""The live terminal table (rich), refreshed a few times per second of wall time."""

from __future__ import annotations

import math
import time
from typing import Any

__all__ = ["LiveTable"]


def _deg(x: float | None) -> str:
    return "—" if x is None else f"{math.degrees(x):+.2f}"


def _num(x: float | None, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


class LiveTable:
    """``update(session)`` after each frame; redraws at most ``hz`` times a second."""

    def __init__(self, hz: float = 4.0) -> None:
        from rich.console import Console
        from rich.live import Live

        self.console = Console()
        self.live = Live(console=self.console, auto_refresh=False, transient=False)
        self.period = 1.0 / hz
        self._last = 0.0

    def __enter__(self) -> LiveTable:
        self.live.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.live.__exit__(*exc)

    def update(self, session: Any, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.period:
            return
        self._last = now
        snap = session.last
        if snap is None:
            return
        self.live.update(self.render(snap, session.count), refresh=True)

    @staticmethod
    def render(snap: dict[str, Any], count: Any) -> Any:
        from rich.table import Table

        tab = Table(title=f"rollid live  t = {snap['t']:.2f} s  frames {count.frames}  "
                    f"verdict {snap.get('verdict') or '—'}"
                    + ("  [HELD: " + ", ".join(snap["stale"]) + " stale]"
                       if snap.get("held") else ""))
        tab.add_column("method")
        for col in ("k1 1/s²", "k2 1/s", "k rad/m", "f_n Hz", "ζ", "deg/g", "φ deg",
                    "φ fused deg", "valid"):
            tab.add_column(col, justify="right")
        for name in ("rls", "smo"):
            m = snap.get(name)
            if m is None:
                continue
            tab.add_row(name, _num(m["k1"], ".2f"), _num(m["k2"], ".3f"),
                        _num(m["k"], ".4f"), _num(m["f_n_Hz"], ".3f"),
                        _num(m["damping_ratio"], ".3f"),
                        _num(m["roll_gradient_deg_per_g"], ".2f"),
                        _deg(m["roll_angle_rad"]), _deg(m["roll_angle_fused_rad"]),
                        "yes" if m["valid"] else "no")
        ref = snap.get("reference_roll_angle_rad")
        if ref is not None:
            tab.caption = f"reference roll angle {math.degrees(ref):+.2f} deg"
        return tab
