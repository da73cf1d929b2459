"""`rollid batch PATH... --out results.parquet`: many files on dask, one results table.

The identification options are those of ``rollid identify``, taken from its command
(same names, help and checks), so the two cannot drift apart.
"""

from __future__ import annotations

import csv
import fnmatch
import inspect
import math
import os
import sys
import time as _time
from pathlib import Path
from typing import Annotated, Any

import typer

from ..record import InputError
from . import app
from ._common import err, out, parse_units
from .identify import SHARED, identify_cmd, shared_options

#: Columns of a --channels map that set a file's options; all others become tag columns.
MAP_OPTIONS = ("time", "ay", "roll_rate", "roll_angle", "speed", "steer", "yaw_rate", "ax",
               "units", "ay_frame", "imu_frame")


def read_channel_map(path: Path) -> list[tuple[str, dict[str, Any], dict[str, str]]]:
    """``--channels map.csv``: rows of (file pattern, options, tags).

    Column ``file`` is a path (relative to the map's folder) or a glob pattern matched
    against the file's name or its path relative to the map's folder; ``time``, ``ay``,
    ``roll_rate``, ``roll_angle``, ``speed``, ``steer``, ``yaw_rate``, ``ax``, ``ay_frame``,
    ``imu_frame`` set
    that option, ``units`` is ``ROLE=UNIT;ROLE=UNIT``; empty cells leave the command
    line's option.  Any other column (e.g. ``vehicle``, ``date``) is copied into the
    results table as a string column.
    """
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read the channel map ({exc})", source=str(path)) from None
    if not rows or "file" not in (rows[0].keys()):
        raise InputError("the channel map needs a header with a 'file' column",
                         source=str(path))
    entries = []
    for i, row in enumerate(rows, start=2):
        pattern = (row.get("file") or "").strip()
        if not pattern:
            raise InputError(f"line {i}: empty 'file'", source=str(path))
        opts: dict[str, Any] = {}
        tags: dict[str, str] = {}
        for key, val in row.items():
            if key is None:
                raise InputError(f"line {i}: more cells than header columns", source=str(path))
            val = (val or "").strip()
            if key == "file" or not val:
                continue
            if key == "units":
                try:
                    opts["units"] = parse_units([u for u in val.split(";") if u.strip()])
                except InputError as exc:
                    raise InputError(f"line {i}: {exc}", source=str(path)) from None
            elif key in MAP_OPTIONS:
                opts[key] = val
            else:
                tags[key] = val
        entries.append((pattern, opts, tags))
    return entries


def per_file_options(files: list[Path], map_path: Path) -> dict[str, dict[str, Any]]:
    """Each file's options from the channel map (the first row that matches it)."""
    entries = read_channel_map(map_path)
    root = map_path.resolve().parent
    per: dict[str, dict[str, Any]] = {}
    for f in files:
        a = os.path.abspath(f)
        try:
            rel = os.path.relpath(a, root)
        except ValueError:
            rel = a
        for pattern, opts, tags in entries:
            exact = os.path.abspath(root / pattern) == a
            if exact or fnmatch.fnmatch(f.name, pattern) or fnmatch.fnmatch(rel, pattern):
                per[a] = {**opts, **({"tags": tags} if tags else {})}
                break
    return per


def _progress(total: int):
    """(callback, stop): a rich bar with ETA on a terminal, else a line per ~10 %."""
    start = _time.monotonic()
    if sys.stderr.isatty():
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        bar = Progress(TextColumn("identifying"), BarColumn(), MofNCompleteColumn(),
                       TextColumn("files, {task.fields[failed]} failed"), TimeElapsedColumn(),
                       TextColumn("ETA"), TimeRemainingColumn(), console=err, transient=True)
        task = bar.add_task("files", total=total, failed=0)
        bar.start()

        def cb(done: int, n: int, failed: int) -> None:
            bar.update(task, completed=done, failed=failed)

        return cb, bar.stop
    step = max(1, math.ceil(total / 10))

    def line(done: int, n: int, failed: int) -> None:
        if done % step and done != n:
            return
        el = _time.monotonic() - start
        eta = el / done * (n - done)
        err.print(f"{done}/{n} files, {failed} failed, {el:.0f} s, ETA {eta:.0f} s",
                  highlight=False)

    return line, lambda: None


def _fingerprint_path(out_path: Path) -> Path:
    name = out_path.name
    for suffix in (".csv.gz", ".parquet", ".csv", ".pq"):
        if name.lower().endswith(suffix):
            return out_path.with_name(name[: -len(suffix)] + ".fingerprint" + name[-len(suffix):])
    return out_path.with_name(name + ".fingerprint.parquet")


def batch_cmd(
    paths: list[str],
    out_path: Path | None,
    workers: int | None,
    scheduler: str | None,
    resume: bool,
    channels: Path | None,
    group_by: str | None,
    force: bool,
    **shared: Any,
) -> None:
    """Identify many files on dask (one task per file) into one results table.

    PATH is a file, a glob pattern (quote it; ** recurses) or a folder (every
    measurement file below it).  A file that cannot be read or identified is one error
    row; the batch goes on and exits 0.  The identification options are those of
    `rollid identify`.  Schema and examples: docs/batch.md.
    """
    from .. import batch

    if out_path is None:
        raise InputError("--out FILE is required (.parquet, .csv or .csv.gz)")
    if not out_path.name.lower().endswith((".parquet", ".pq", ".csv", ".csv.gz")):
        raise InputError(f"{out_path}: --out must end in .parquet, .csv or .csv.gz")
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    if workers is not None and scheduler is not None:
        raise InputError("--workers and --scheduler exclude each other (the cluster at "
                         "--scheduler has its own workers)")
    opts = shared_options(**shared)
    options = {**opts.read, **opts.identify, **opts.results, "imu_frame": opts.imu_frame,
               "flip": opts.flip, "longest": opts.longest}
    fp_path = _fingerprint_path(out_path)
    # never the outputs (or the channel map) as inputs, when a folder or glob holds them
    files = batch.expand_paths(paths,
                               exclude=[out_path, fp_path, *([channels] if channels else [])])
    from ..io.safe_write import check_outputs, table_outputs

    # before any work: the table may replace only an earlier rollid table (or --force)
    check_outputs([*files, *([channels] if channels else [])],
                  [*table_outputs(out_path), *(table_outputs(fp_path) if group_by else [])],
                  force=force)
    per = per_file_options(files, channels) if channels is not None else {}
    if group_by is not None:
        tags = sorted({t for o in per.values() for t in o.get("tags", {})})
        batch.group_keys(batch.frame([], tags), group_by)   # a bad regex fails before the work
    where = (f"the dask cluster at {scheduler}" if scheduler is not None
             else f"{workers or os.cpu_count()} local worker processes")
    out.print(f"{len(files)} files on {where}", highlight=False)
    t0 = _time.monotonic()
    with batch.open_client(workers, scheduler) as client:
        t_cluster = _time.monotonic() - t0
        cb, stop = _progress(len(files))
        try:
            table, summary = batch.run_batch(files, options, client=client, per_file=per,
                                             out=out_path, resume=resume, progress=cb)
        finally:
            stop()
    total = _time.monotonic() - t0
    for msg in summary.failures[:10]:
        err.print(f"  failed  {msg}", highlight=False, soft_wrap=True)
    if len(summary.failures) > 10:
        err.print(f"  ... and {len(summary.failures) - 10} more (status 'error' in the table)",
                  highlight=False)
    out.print(f"{summary.files} files: {summary.ok} ok, {summary.failed} failed, "
              f"{summary.skipped} skipped (unchanged, --resume); {summary.rows} rows",
              highlight=False)
    out.print(f"{summary.samples} samples identified in {total:.1f} s, "
              f"{summary.samples / total:,.0f} samples/s (cluster start {t_cluster:.1f} s)",
              highlight=False)
    out.print(f"wrote {out_path}", highlight=False)
    if group_by is not None:
        fp = batch.fingerprint(table, group_by)
        batch.write_table_atomic(fp, fp_path)
        _print_fingerprint(fp)
        out.print(f"wrote {fp_path}", highlight=False)


def _print_fingerprint(fp: Any) -> None:
    from rich.table import Table

    if not len(fp):
        out.print("fingerprint: no group had a drive identified", highlight=False)
        return
    tab = Table(title="roll fingerprint per group (median ± robust spread; n drives)")
    for col in ("group", "method", "files", "roll gradient [deg/g]", "f_n [Hz]", "ζ [-]",
                "outliers", "gradient drift [deg/g/yr]"):
        tab.add_column(col)

    def ms(r: Any, q: str, d: int) -> str:
        m, s, n = r[f"{q}_median"], r[f"{q}_spread"], r[f"{q}_n"]
        if not math.isfinite(m):
            return "-"
        return f"{m:.{d}f}" + (f" ± {s:.{d}f}" if math.isfinite(s) else "") + f" ({n})"

    for _, r in fp.iterrows():
        drift = r["roll_gradient_used_deg_per_g_drift_per_year"]
        lo = r["roll_gradient_used_deg_per_g_drift_ci95_lo"]
        hi = r["roll_gradient_used_deg_per_g_drift_ci95_hi"]
        dtxt = "-" if not math.isfinite(drift) else (
            f"{drift:+.3g}" + (f" [{lo:+.3g}, {hi:+.3g}]" if math.isfinite(lo) else ""))
        outl = "; ".join(s for s in (r["roll_gradient_used_deg_per_g_outliers"],
                                     r["f_n_Hz_outliers"], r["damping_ratio_outliers"]) if s)
        tab.add_row(str(r["group"]), str(r["method"]), str(r["files"]),
                    ms(r, "roll_gradient_used_deg_per_g", 2), ms(r, "f_n_Hz", 2),
                    ms(r, "damping_ratio", 2), outl or "-", dtxt)
    out.print(tab)


def _register_batch() -> None:
    """Register ``batch`` with its own options followed by identify's shared ones."""
    own = [
        inspect.Parameter("paths", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=Annotated[
            list[str], typer.Argument(help="Files, glob patterns or folders.", metavar="PATH",
                                      show_default=False)]),
        inspect.Parameter("out_path", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                          annotation=Annotated[Path | None, typer.Option(
                              "--out", help="Results table: .parquet, or .csv / .csv.gz "
                              "(written atomically).")]),
        inspect.Parameter("workers", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                          annotation=Annotated[int | None, typer.Option(
                              "--workers", help="Local worker processes (default: the "
                              "machine's cores).")]),
        inspect.Parameter("scheduler", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                          annotation=Annotated[str | None, typer.Option(
                              "--scheduler", help="Run on the existing dask cluster at "
                              "tcp://HOST:PORT instead of local processes.")]),
        inspect.Parameter("resume", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=False,
                          annotation=Annotated[bool, typer.Option(
                              "--resume", help="Keep the rows already in --out of files "
                              "unchanged since (size, mtime, options); run only the others.")]),
        inspect.Parameter("channels", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                          annotation=Annotated[Path | None, typer.Option(
                              "--channels", help="Per-file channel map (CSV): a 'file' "
                              "column (path or glob) and any of time, ay, roll_rate, "
                              "roll_angle, speed, steer, yaw_rate, ax, units "
                              "(ROLE=UNIT;...), ay_frame, "
                              "imu_frame; other columns (vehicle, date) are copied into the "
                              "table.")]),
        inspect.Parameter("group_by", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                          annotation=Annotated[str | None, typer.Option(
                              "--group-by", help="Vehicle of each file: a column of the "
                              "table (e.g. from --channels) or a regular expression on the "
                              "path (group 'vehicle' or the first group); writes a "
                              "fingerprint table per vehicle beside --out.")]),
        inspect.Parameter("force", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=False,
                          annotation=Annotated[bool, typer.Option(
                              "--force", help="Replace an existing --out (or fingerprint) "
                              "that rollid did not write.")]),
    ]
    ident = inspect.signature(identify_cmd, eval_str=True).parameters
    shared = [ident[n].replace(kind=inspect.Parameter.POSITIONAL_OR_KEYWORD) for n in SHARED]

    def command(**kwargs: Any) -> None:
        mine = {p.name: kwargs.pop(p.name) for p in own}
        batch_cmd(**mine, **kwargs)

    command.__signature__ = inspect.Signature(own + shared)  # type: ignore[attr-defined]
    command.__doc__ = batch_cmd.__doc__
    command.__name__ = "batch"
    app.command("batch")(command)


_register_batch()
