"""What the ``rollid`` sub-commands share: reading options, printing, progress."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.measure import Measurement
from rich.table import Table
from rich.text import Text

from ..numfmt import fmt
from ..record import InputError, Record
from . import printable

#: Printed output (tables, notes) goes to stdout; errors and progress to stderr.


def _out_width() -> int | None:
    """COLUMNS when set; the terminal's width; else (a pipe, a file) 110 columns, where the
    tables fit side by side.  Narrower consoles get the tables stacked per method."""
    cols = os.environ.get("COLUMNS", "")
    if cols.isdigit() and int(cols) > 0:
        return int(cols)
    return None if sys.stdout.isatty() else 110


out = Console(highlight=False, soft_wrap=False, width=_out_width())
err = Console(stderr=True, highlight=False, soft_wrap=True)

METHOD_NAMES = {"rls": "RLS (method 1)", "smo": "observer (method 2)",
                "oe": "output error (method 3)"}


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
    console.print(Text(printable(f"{rec.source}{seg}: {rec.n} samples, {rec.duration:.2f} s "
                                 f"at {rec.fs:.6g} Hz (t = {rec.t[0]:.3f} ... "
                                 f"{rec.t[-1]:.3f} s), a_y frame: {rec.ay_frame}"),
                       style="bold"), soft_wrap=True)
    for line in meta.get("picked", []):
        console.print(Text(printable(f"  channel  {line}")), soft_wrap=True)
    for line in meta.get("notes", []):
        console.print(Text(printable(f"  note     {line}"), style="dim"), soft_wrap=True)
    for line in meta.get("warnings", []):
        console.print(Text(printable(f"  warning  {line}"), style="yellow"), soft_wrap=True)


def _f(x: Any, key: str | None = None) -> str:
    return fmt(x, key)


def _ci(x: Any, key: str) -> str:
    """A [lo, hi] interval, both ends written as the figure ``key`` is."""
    if not (isinstance(x, list | tuple) and len(x) == 2):
        return "-"
    lo, hi = fmt(x[0], key), fmt(x[1], key)
    return "-" if "-" in (lo, hi) else f"[{lo}, {hi}]"


#: Rows that carry a 95 % interval (shown under the value when a method has one).
_CI_ROWS = ("k1", "k2", "k", "f_n_Hz", "damping_ratio", "roll_gradient_deg_per_g",
            "gain_1Hz_deg_per_g", "phase_1Hz_deg")


# (label, key in the method entry)
_ROWS: list[tuple[str, str]] = [
    ("k1 [1/s²]", "k1"),
    ("k2 [1/s]", "k2"),
    ("k [rad/m]", "k"),
    ("eigenfrequency f_n [Hz]", "f_n_Hz"),
    ("damping ratio ζ [-]", "damping_ratio"),
    ("roll gradient [deg/g]", "roll_gradient_deg_per_g"),
    ("roll gradient [deg/(m/s²)]", "roll_gradient_deg_per_ms2"),
    ("roll gain at 1 Hz [deg/g]", "gain_1Hz_deg_per_g"),
    ("roll phase at 1 Hz [deg]", "phase_1Hz_deg"),
    ("valid (dynamic model)", "valid"),
    ("identifiable", "identifiable"),
    ("model used for φ", "model_used"),
    ("roll gradient used [deg/g]", "roll_gradient_used_deg_per_g"),
    ("settle time [s]", "settle_time_s"),
]
_ERROR_ROWS: list[tuple[str, str]] = [
    ("from t [s]", "t_from_s"),
    ("max |e_φ| [deg]", "max_abs_e_phi_deg"),
    ("max |e_φ| [% of max |φ|]", "max_abs_e_phi_pct"),
    ("RMS e_φ [deg]", "rms_e_phi_deg"),
    ("max |e_φ̇| [deg/s]", "max_abs_e_phidot_deg_s"),
]
#: The error groups of a method entry, headline first: (entry key, heading).
ERROR_GROUPS: list[tuple[str, str]] = [
    ("errors_final", "roll angle used (final model)"),
    ("errors", "online estimate (causal, as the paper)"),
    ("errors_fused", "online, fused with the roll rate"),
]
_K_SOURCE_SHORT = {"rls": "RLS final (non-causal)", "rls-online": "RLS online",
                   "user": "given"}


def _k_from(m: dict[str, Any]) -> str:
    if m.get("k") is None and not m.get("valid"):
        diag = (m.get("diagnostics") or {})
        if "k" not in diag:
            return "-"     # the method did not run (e.g. no k to take from Method 1)
    src = (m.get("diagnostics") or {}).get("k_source")
    return _K_SOURCE_SHORT.get(src, "estimated" if m.get("method") == "rls" else "-")


def _new_table(title: str | None, first: str) -> Table:
    table = Table(title=title, title_justify="left")
    table.add_column(first, no_wrap=True)
    return table


def results_table(data: dict[str, Any], *, truth: dict[str, Any] | None = None,
                  title: str | None = None, only: str | None = None) -> Table:
    """The identified models of :func:`rollid.io.results_dict` output, one column per
    method (and a column of true values ``truth``, same keys, when known); ``only``
    one method's column."""
    methods = {k: v for k, v in data["methods"].items() if only is None or k == only}
    table = _new_table(title, "quantity")
    if truth is not None:
        table.add_column("true", justify="right", style="green", no_wrap=True)
    for name in methods:
        table.add_column(METHOD_NAMES.get(name, name), justify="right", no_wrap=True)
    with_ci = any(m.get("k1_ci95") for m in methods.values())
    for label, key in _ROWS:
        cells = [label]
        if truth is not None:
            cells.append(_f(truth.get(key), key) if key in truth else "")
        cells += [_f(m.get(key), key) for m in methods.values()]
        table.add_row(*map(Text, cells))
        if with_ci and key in _CI_ROWS:
            cells = ["  95 % interval"] + ([""] if truth is not None else [])
            cells += [_ci(m.get(key + "_ci95"), key) for m in methods.values()]
            table.add_row(*map(Text, cells))
    cells = ["k from"] + ([""] if truth is not None else [])
    table.add_row(*map(Text, cells + [_k_from(m) for m in methods.values()]))
    if any(m.get("physical") for m in methods.values()):
        for label, key in (("c_e [N·m/rad]", "c_e"), ("d_e [N·m·s/rad]", "d_e"),
                           ("m_s·h_r [kg·m]", "ms_hr"), ("h_r [m]", "h_r")):
            cells = [label] + ([""] if truth is not None else [])
            cells += [_f((m.get("physical") or {}).get(key), key) for m in methods.values()]
            table.add_row(*map(Text, cells))
    return table


def errors_table(data: dict[str, Any], *, paper: dict[str, dict[str, float]] | None = None,
                 title: str | None = None, only: str | None = None) -> Table | None:
    """The error figures against the reference roll angle (``None`` without one), the
    roll angle used first, with the paper's figures beside each method's online ones when
    ``paper`` is given.  An online estimate that is not a valid dynamic model shows
    "invalid" instead of numbers (they are in the JSON, and the notes say why)."""
    methods = {k: v for k, v in data["methods"].items() if only is None or k == only}
    if not any(m.get(g) for m in methods.values() for g, _ in ERROR_GROUPS):
        return None
    table = _new_table(title, "vs the reference roll angle")
    for name in methods:
        table.add_column(METHOD_NAMES.get(name, name), justify="right", no_wrap=True)
        if paper is not None and name in paper:
            table.add_column(f"paper, {name}", justify="right", style="cyan", no_wrap=True)
    ncols = sum(1 + (paper is not None and n in paper) for n in methods)
    for which, heading in ERROR_GROUPS:
        if not any(m.get(which) for m in methods.values()):
            continue
        if which == "errors" and not any(m.get("errors_online_valid")
                                         for m in methods.values()):
            continue    # no valid online estimate: the notes say so, no rows of "invalid"
        table.add_row(Text(heading, style="bold"), *[Text("")] * ncols)
        for label, key in _ERROR_ROWS:
            cells = ["  " + label]
            for name, m in methods.items():
                figs = m.get(which)
                if which == "errors" and figs and not m.get("errors_online_valid"):
                    cells.append("invalid")
                else:
                    cells.append(_f((figs or {}).get(key), key))
                if paper is not None and name in paper:
                    # the paper's figures are for its online, settled estimates
                    cells.append(_f(paper[name].get(key), key) if which == "errors" else "")
            table.add_row(*map(Text, cells))
    return table


def _width(console: Console, table: Table) -> int:
    # measured without the console's limit: the clamped measure hides an overflow
    return Measurement.get(console, console.options.update_width(10_000), table).maximum


def print_fitting(console: Console, wide: Table | None, narrow: list[Table | None]) -> None:
    """``wide`` when the console is wide enough for it, else the ``narrow`` tables stacked
    (one per method): numbers are never cut."""
    if wide is None:
        return
    if _width(console, wide) <= console.width:
        console.print(wide)
        return
    for t in narrow:
        if t is not None:
            console.print(t)


def print_results(data: dict[str, Any], *, truth: dict[str, Any] | None = None,
                  paper: dict[str, dict[str, float]] | None = None,
                  console: Console = out) -> None:
    """Both tables (stacked per method on a narrow terminal) and the methods' reasons."""
    names = list(data["methods"])
    print_fitting(console, results_table(data, truth=truth),
                  [results_table(data, truth=truth, only=n) for n in names])
    errs = errors_table(data, paper=paper)
    if errs is not None:
        print_fitting(console, errs, [errors_table(data, paper=paper, only=n) for n in names])
        console.print(Text(f"  error window: {data.get('error_window', '')}", style="dim"),
                      soft_wrap=True)
    print_reasons(data, console)


def print_reasons(data: dict[str, Any], console: Console = out) -> None:
    for line in data.get("preprocessing_notes") or []:
        console.print(Text(printable(f"  note     {line}"), style="dim"), soft_wrap=True)
    road = data.get("road")
    if road:
        line = (f"  road     bank {fmt(road['bank_deg_min'], digits=3)} to "
                f"{fmt(road['bank_deg_max'], digits=3)} deg; roll to the horizontal from "
                f"{road['roll_horizontal_source']}")
        ef = road.get("roll_angle_abs_vs_reference")
        if ef:
            line += (f"; against the reference: RMS {fmt(ef['rms_e_phi_deg'], 'rms_e_phi_deg')}"
                     f" deg, max {fmt(ef['max_abs_e_phi_deg'], 'max_abs_e_phi_deg')} deg "
                     f"(from {fmt(ef['t_from_s'], 't_from_s')} s)")
        console.print(Text(line), soft_wrap=True)
    verdict = data.get("identifiability") or {}
    if verdict.get("identifiable"):
        console.print(Text(printable(f"  identifiable: {verdict['identifiable']}"),
                           style="bold"), soft_wrap=True)
        for reason in verdict.get("reasons") or []:
            console.print(Text(printable(f"    {reason}"), style="dim"), soft_wrap=True)
    for w in verdict.get("windows") or []:
        console.print(Text(f"  window {w['t_start_s']:.1f}-{w['t_end_s']:.1f} s: "
                           f"{w['identifiable']}"), soft_wrap=True)
    for name, m in data["methods"].items():
        used = m.get("roll_angle_used") or {}
        if used.get("description"):
            console.print(Text(f"  {name}: roll angle: {used['description']}",
                               style="bold"), soft_wrap=True)
        for reason in m.get("reasons") or []:
            style = "dim" if m.get("valid") else "yellow"
            console.print(Text(printable(f"  {name}: {reason}"), style=style), soft_wrap=True)
        for note in m.get("notes") or []:
            console.print(Text(printable(f"  {name}: {note}"), style="yellow"), soft_wrap=True)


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
