"""What the ``rollid`` sub-commands share: reading options, printing, progress."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from ..record import InputError, Record

#: Printed output (tables, notes) goes to stdout; errors and progress to stderr.
# Tables need more than the 80 columns rich assumes when output is not a terminal.
out = Console(highlight=False, soft_wrap=False, width=None if sys.stdout.isatty() else 110)
err = Console(stderr=True, highlight=False, soft_wrap=True)

METHOD_NAMES = {"rls": "RLS (method 1)", "smo": "observer (method 2)"}


def identifier() -> Callable[..., Any]:
    """``rollid.identify.identify_record``, imported late so that ``--help`` and the
    readers work even where the identifiers cannot be imported."""
    from ..identify import identify_record

    return identify_record


def parse_units(items: list[str] | None) -> dict[str, str]:
    """``["roll_rate=deg/s", "ay=g"]`` -> ``{"roll_rate": "deg/s", "ay": "g"}``."""
    units: dict[str, str] = {}
    for item in items or []:
        if "=" not in item:
            raise InputError(f"--unit wants ROLE=UNIT (e.g. roll_rate=deg/s), got '{item}'")
        role, unit = item.split("=", 1)
        if not role.strip() or not unit.strip():
            raise InputError(f"--unit wants ROLE=UNIT (e.g. roll_rate=deg/s), got '{item}'")
        units[role.strip()] = unit.strip()
    return units


def print_record(rec: Record, console: Console = out) -> None:
    """Say which channels were picked, what the reader did and what looks wrong."""
    meta = rec.meta
    seg = ""
    if meta.get("segments", 1) > 1:
        seg = f", segment {meta['segment'] + 1} of {meta['segments']}"
    console.print(Text(f"{rec.source}{seg}: {rec.n} samples, {rec.duration:.2f} s at "
                       f"{rec.fs:.6g} Hz (t = {rec.t[0]:.3f} ... {rec.t[-1]:.3f} s), "
                       f"a_y frame: {rec.ay_frame}", style="bold"), soft_wrap=True)
    for line in meta.get("picked", []):
        console.print(Text(f"  channel  {line}"), soft_wrap=True)
    for line in meta.get("notes", []):
        console.print(Text(f"  note     {line}", style="dim"), soft_wrap=True)
    for line in meta.get("warnings", []):
        console.print(Text(f"  warning  {line}", style="yellow"), soft_wrap=True)


def _f(x: Any, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


# (label, key in the method entry or callable, digits)
_ROWS: list[tuple[str, str, int]] = [
    ("k1 [1/s²]", "k1", 5),
    ("k2 [1/s]", "k2", 4),
    ("k [rad/m]", "k", 4),
    ("eigenfrequency f_n [Hz]", "f_n_Hz", 4),
    ("damping ratio ζ [-]", "damping_ratio", 3),
    ("roll gradient [deg/g]", "roll_gradient_deg_per_g", 4),
    ("roll gradient [deg/(m/s²)]", "roll_gradient_deg_per_ms2", 4),
    ("roll gain at 1 Hz [deg/g]", "gain_1Hz_deg_per_g", 4),
    ("roll phase at 1 Hz [deg]", "phase_1Hz_deg", 4),
    ("valid (dynamic model)", "valid", 0),
    ("identifiable", "identifiable", 0),
    ("model used for φ", "model_used", 0),
    ("roll gradient used [deg/g]", "roll_gradient_used_deg_per_g", 4),
    ("settle time [s]", "settle_time_s", 3),
]
_ERROR_ROWS: list[tuple[str, str, int]] = [
    ("from t [s]", "t_from_s", 4),
    ("max |e_φ| [deg]", "max_abs_e_phi_deg", 3),
    ("max |e_φ| [% of max |φ|]", "max_abs_e_phi_pct", 3),
    ("RMS e_φ [deg]", "rms_e_phi_deg", 3),
    ("max |e_φ̇| [deg/s]", "max_abs_e_phidot_deg_s", 3),
]


def _method_columns(table: Table, methods: dict[str, Any], paper: dict | None) -> None:
    for name in methods:
        table.add_column(METHOD_NAMES.get(name, name), justify="right")
        if paper is not None and name in paper:
            table.add_column(f"paper, {name}", justify="right", style="cyan")


def results_table(data: dict[str, Any], *, truth: dict[str, Any] | None = None,
                  title: str | None = None) -> Table:
    """The identified models of :func:`rollid.io.results_dict` output, one column per
    method (and a column of true values ``truth``, same keys, when known)."""
    methods = data["methods"]
    table = Table(title=title, title_justify="left")
    table.add_column("quantity", no_wrap=True)
    if truth is not None:
        table.add_column("true", justify="right", style="green")
    _method_columns(table, methods, None)
    for label, key, digits in _ROWS:
        cells = [label]
        if truth is not None:
            cells.append(_f(truth.get(key), digits) if key in truth else "")
        cells += [_f(m.get(key), digits) for m in methods.values()]
        table.add_row(*map(Text, cells))
    if any("physical" in m for m in methods.values()):
        for label, key in (("c_e [N·m/rad]", "c_e"), ("d_e [N·m·s/rad]", "d_e"),
                           ("m_s·h_r [kg·m]", "ms_hr"), ("h_r [m]", "h_r")):
            cells = [label] + ([""] if truth is not None else [])
            cells += [_f((m.get("physical") or {}).get(key), 5) for m in methods.values()]
            table.add_row(*map(Text, cells))
    return table


def errors_table(data: dict[str, Any], *, paper: dict[str, dict[str, float]] | None = None,
                 title: str | None = None) -> Table | None:
    """The error figures against the reference roll angle (``None`` without one), with
    the paper's reported figures beside each method's when ``paper`` is given."""
    methods = data["methods"]
    if not any("errors" in m for m in methods.values()):
        return None
    table = Table(title=title, title_justify="left")
    table.add_column("vs the reference roll angle", no_wrap=True)
    _method_columns(table, methods, paper)
    for which, prefix in (("errors", "online: "), ("errors_fused", "online, fused: "),
                          ("errors_final", "final model: ")):
        if not any(which in m for m in methods.values()):
            continue
        for label, key, digits in _ERROR_ROWS:
            cells = [prefix + label]
            for name, m in methods.items():
                cells.append(_f((m.get(which) or {}).get(key), digits))
                if paper is not None and name in paper:
                    # the paper's figures are for its online, settled estimates
                    cells.append(_f(paper[name].get(key), digits) if which == "errors"
                                 else "")
            table.add_row(*map(Text, cells))
    return table


def print_results(data: dict[str, Any], *, truth: dict[str, Any] | None = None,
                  paper: dict[str, dict[str, float]] | None = None,
                  console: Console = out) -> None:
    """Both tables and the methods' reasons."""
    console.print(results_table(data, truth=truth))
    errs = errors_table(data, paper=paper)
    if errs is not None:
        console.print(errs)
    print_reasons(data, console)


def print_reasons(data: dict[str, Any], console: Console = out) -> None:
    for line in data.get("preprocessing_notes") or []:
        console.print(Text(f"  note     {line}", style="dim"), soft_wrap=True)
    verdict = data.get("identifiability") or {}
    if verdict.get("identifiable"):
        console.print(Text(f"  identifiable: {verdict['identifiable']}", style="bold"),
                      soft_wrap=True)
        for reason in verdict.get("reasons") or []:
            console.print(Text(f"    {reason}", style="dim"), soft_wrap=True)
    for w in verdict.get("windows") or []:
        console.print(Text(f"  window {w['t_start_s']:.1f}-{w['t_end_s']:.1f} s: "
                           f"{w['identifiable']}"), soft_wrap=True)
    for name, m in data["methods"].items():
        for reason in m.get("reasons") or []:
            style = "dim" if m.get("valid") else "yellow"
            console.print(Text(f"  {name}: {reason}", style=style), soft_wrap=True)


@contextmanager
def progress(label: str, *, stages: int = 1, enabled: bool | None = None
             ) -> Iterator[Callable[..., None]]:
    """A progress callback for long work; a rich bar on stderr only when it is a terminal.

    The callback takes a stage name (each call starts the next of ``stages``) or a
    fraction done.  The bar appears only after a second, so quick runs print nothing.
    """
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        yield lambda *a, **k: None
        return
    import time

    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    start = time.monotonic()
    bar = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                   TimeElapsedColumn(), console=err, transient=True)
    task = bar.add_task(label, total=float(stages))
    state = {"started": False, "stage": -1}

    def update(what: Any = None, *_: Any, **__: Any) -> None:
        if isinstance(what, str):
            state["stage"] += 1
            bar.update(task, completed=float(max(state["stage"], 0)),
                       description=f"{label}: {what}")
        elif isinstance(what, int | float):
            bar.update(task, completed=float(what) * stages)
        if not state["started"] and time.monotonic() - start > 1.0:
            bar.start()
            state["started"] = True

    try:
        yield update
    finally:
        if state["started"]:
            bar.stop()


def numbered(path: Path, i: int, n: int) -> Path:
    """``out.csv`` -> ``out.2.csv`` for the i-th of n results (unchanged when n == 1)."""
    if n == 1:
        return path
    name = path.name
    for suffix in (".csv.gz", ".parquet", ".csv", ".json", ".pq"):
        if name.lower().endswith(suffix):
            return path.with_name(f"{name[: -len(suffix)]}.{i + 1}{name[-len(suffix):]}")
    return path.with_name(f"{name}.{i + 1}")
