"""Fleet runs: many drive files, one results table, a roll fingerprint per vehicle.

:func:`map_file` is the unit of work: one file in, its rows out (a row per segment and
method), never raising for what a file contains — a file that cannot be read or
identified is one ``error`` row.  It is a pure, picklable, module-level function, so any
engine can map it over paths: :func:`run_batch` does it on ``dask.distributed`` (a
``LocalCluster`` of processes by default, or an existing scheduler), Spark's
``mapInPandas`` and Ray the same way (``docs/batch.md``).  :func:`fingerprint` summarises
the table per vehicle: median and spread of roll gradient, f_n and ζ, outlier drives and
drift over time.

The values in a row are those of :func:`rollid.io.results_dict` (the JSON of
``rollid identify``) under the same names, so a figure means the same everywhere.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import glob
import inspect
import json
import math
import os
import re
import time as _time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from .threads import SINGLE_THREADED

__all__ = [
    "SCHEMA",
    "WORKER_ENVIRON",
    "BatchSummary",
    "Column",
    "expand_paths",
    "file_stamp",
    "fingerprint",
    "map_file",
    "open_client",
    "options_key",
    "read_table",
    "run_batch",
    "spark_schema",
    "write_table_atomic",
]


class Column(NamedTuple):
    name: str
    dtype: str       # pandas dtype of the column
    unit: str        # "" when dimensionless or not a quantity
    doc: str


#: Quantities that carry a 95 % interval (``<name>_ci95_lo`` / ``_hi``) when the result
#: has one (``MethodResult.uncertainty["<name>_ci95"]`` or the JSON entry's key).
CI_QUANTITIES = ("k1", "k2", "k", "f_n_Hz", "damping_ratio", "roll_gradient_used_deg_per_g")

_C = Column
SCHEMA: tuple[Column, ...] = (
    _C("file", "string", "", "absolute path of the measurement file"),
    _C("file_size", "Int64", "B", "its size when read (resume compares it)"),
    _C("file_mtime_ns", "Int64", "ns", "its modification time when read (resume compares it)"),
    _C("file_date", "datetime64[ns, UTC]", "", "date of the drive: the channel map's 'date' "
       "column, else a date (YYYY-MM-DD, YYYY_MM_DD or YYYYMMDD, optionally with hhmmss) in "
       "the file name or its folders; empty when neither"),
    _C("format", "string", "", "file format as read (csv, parquet, mdf, erg, mat)"),
    _C("segment", "Int64", "", "0-based segment of the file (gaps split a file); empty on a "
       "row of a file that failed before segmenting"),
    _C("segments", "Int64", "", "segments the file was split into"),
    _C("t_start", "float64", "s", "first time stamp of the segment"),
    _C("t_end", "float64", "s", "last time stamp of the segment"),
    _C("n_samples", "Int64", "", "samples in the segment"),
    _C("fs_Hz", "float64", "Hz", "sample rate of the segment"),
    _C("ay_frame", "string", "", "body (chassis-fixed a_y) or road (gravity-compensated)"),
    _C("reference_roll_angle", "boolean", "", "whether a reference roll angle was read "
       "(then the error figures are filled)"),
    _C("method", "string", "", "rls, smo, ... (JSON methods key); empty on an error row that "
       "concerns the whole file or segment"),
    _C("status", "string", "", "ok | error"),
    _C("error_type", "string", "", "the exception's class: InputError for what the file "
       "contains (unreadable, a channel missing, no lateral excitation), another name for a "
       "failure inside rollid or the worker"),
    _C("error", "string", "", "the one-line message of an error row"),
    _C("verdict", "string", "", "what the record identifies: dynamic | gradient | none "
       "(JSON methods.<m>.identifiable)"),
    _C("model_used", "string", "", "what gives the roll angle: dynamic | gradient | none"),
    _C("valid", "boolean", "", "whether the method's final model may be used"),
    _C("k1", "float64", "1/s^2", "c_e/J_xs of the final model"),
    _C("k2", "float64", "1/s", "d_e/J_xs of the final model"),
    _C("k", "float64", "rad/m", "m_s*h_r/J_xs of the final model"),
    _C("f_n_Hz", "float64", "Hz", "undamped roll eigenfrequency of the final model"),
    _C("damping_ratio", "float64", "", "roll damping ratio ζ of the final model"),
    _C("roll_gradient_deg_per_g", "float64", "deg/g", "roll gradient k/k1 of the final model"),
    _C("roll_gradient_used_deg_per_g", "float64", "deg/g", "roll gradient of the model used "
       "(dynamic model, or the static gradient fit when only that is identifiable)"),
    *(c for q, u in (("k1", "1/s^2"), ("k2", "1/s"), ("k", "rad/m"), ("f_n_Hz", "Hz"),
                     ("damping_ratio", ""), ("roll_gradient_used_deg_per_g", "deg/g"))
      for c in (_C(f"{q}_ci95_lo", "float64", u, f"lower end of the 95 % interval of {q}"),
                _C(f"{q}_ci95_hi", "float64", u, f"upper end of the 95 % interval of {q}"))),
    _C("skew_s", "float64", "s", "delay of a_y behind the roll rate that was compensated "
       "(--skew); empty when not asked for or not identifiable"),
    _C("bank_mean_deg", "float64", "deg", "mean road bank angle over the segment, estimated "
       "from speed and yaw rate (--bank auto); empty without them"),
    _C("max_abs_e_phi_deg", "float64", "deg", "online roll angle: max |φ − φ̂| after settling "
       "(with a reference; JSON errors)"),
    _C("max_abs_e_phi_pct", "float64", "%", "that in % of max |φ|"),
    _C("rms_e_phi_deg", "float64", "deg", "online roll angle: RMS of φ − φ̂ after settling"),
    _C("max_abs_e_phidot_deg_s", "float64", "deg/s", "online roll rate: max |φ̇ − φ̂̇|"),
    _C("max_abs_e_phi_final_deg", "float64", "deg", "roll angle of the model finally used, "
       "over the whole record: max |φ − φ̂| (JSON errors_final)"),
    _C("rms_e_phi_final_deg", "float64", "deg", "the same, RMS"),
    _C("elapsed_s", "float64", "s", "compute time of the whole file inside its task (read, "
       "identify all segments); the same on every row of the file"),
    _C("rollid_version", "string", "", "rollid version that computed the row"),
    _C("options", "string", "", "the file's options as canonical JSON (resume compares it)"),
)
COLUMNS = tuple(c.name for c in SCHEMA)
_DTYPES = {c.name: c.dtype for c in SCHEMA}
_UNITS = {c.name: c.unit for c in SCHEMA if c.unit}

# the option groups map_file takes, by the functions that take them
_RESULT_KEYS = ("settle", "J_xs", "m_s")
_OWN_KEYS = ("imu_frame", "flip", "longest", "tags")


def _keys(func: Callable[..., Any], drop: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(n for n, p in inspect.signature(func).parameters.items()
                 if p.kind is p.KEYWORD_ONLY and n not in drop)


@dataclass(frozen=True)
class _Keys:
    read: tuple[str, ...]
    identify: tuple[str, ...]


_KEYS: _Keys | None = None


def _option_keys() -> _Keys:
    # looked up from the functions themselves so that a new option of the reader or of
    # identify_record is accepted here without a second list to keep in step
    global _KEYS
    if _KEYS is None:
        from .identify import identify_record
        from .io import read_records

        _KEYS = _Keys(_keys(read_records, ()), _keys(identify_record, ("progress",)))
    return _KEYS


_SPARK = {"string": "string", "Int64": "bigint", "float64": "double", "boolean": "boolean",
          "datetime64[ns, UTC]": "timestamp"}


def spark_schema(tags: Sequence[str] = ()) -> str:
    """The results schema as a Spark DDL string (for ``mapInPandas``), tag columns last."""
    return ", ".join([f"`{c.name}` {_SPARK[c.dtype]}" for c in SCHEMA]
                     + [f"`{t}` string" for t in tags])


def options_key(options: Mapping[str, Any]) -> str:
    """``options`` as canonical JSON: what resume compares and the ``options`` column."""
    from .io.writers import jsonable

    return json.dumps(jsonable(dict(options)), sort_keys=True, separators=(",", ":"),
                      allow_nan=False)


def file_stamp(path: str | Path) -> tuple[int, int]:
    """(size [B], modification time [ns]) of ``path``."""
    st = os.stat(path)
    return int(st.st_size), int(st.st_mtime_ns)


_DATE = re.compile(r"(?<!\d)((?:19|20)\d\d)([-_.]?)(\d\d)\2(\d\d)"
                   r"(?:[T_ -]?(\d\d)[-_:.]?(\d\d)[-_:.]?(\d\d))?(?!\d)")


def file_date(path: str | Path, tags: Mapping[str, Any] | None = None) -> pd.Timestamp:
    """The drive's date: ``tags["date"]``, else one in the file name, else in its folders
    (nearest first); ``NaT`` when there is none."""
    if tags and tags.get("date") not in (None, ""):
        ts = pd.Timestamp(tags["date"])
        return ts.tz_localize("UTC") if ts.tzinfo is None else ts.tz_convert("UTC")
    for part in reversed(Path(path).parts):
        for m in _DATE.finditer(part):
            y, _, mo, d, hh, mm, ss = m.groups()
            try:
                return pd.Timestamp(dt.datetime(int(y), int(mo), int(d), int(hh or 0),
                                                int(mm or 0), int(ss or 0),
                                                tzinfo=dt.UTC))
            except ValueError:   # 20119999: digits, not a date
                continue
    return pd.NaT


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _f(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


def _interval(v: Any) -> tuple[float, float]:
    if isinstance(v, list | tuple | np.ndarray) and len(v) == 2:
        return _f(v[0]), _f(v[1])
    return math.nan, math.nan


def _bank_mean_deg(ident: Any) -> float:
    # the road bank estimated from speed and yaw rate (rollid.road), when there is one
    bank = getattr(getattr(ident, "road", None), "bank", None)
    if bank is None:
        return math.nan
    b = np.asarray(bank, dtype=float)
    return math.degrees(float(np.nanmean(b))) if np.isfinite(b).any() else math.nan


def frame(rows: Sequence[Mapping[str, Any]], tags: Sequence[str] = ()) -> pd.DataFrame:
    """Rows as a table with the schema's columns and dtypes (then the tag columns)."""
    df = pd.DataFrame(list(rows), columns=[*COLUMNS, *tags])
    for c in COLUMNS:
        if _DTYPES[c].startswith("datetime64"):
            df[c] = pd.to_datetime(df[c], utc=True).astype(_DTYPES[c])
        else:
            df[c] = df[c].astype(_DTYPES[c])
    for c in tags:
        df[c] = df[c].astype("string")
    return df


def _error_row(base: Mapping[str, Any], exc: BaseException) -> dict[str, Any]:
    return {**base, "status": "error", "error_type": type(exc).__name__,
            "error": _one_line(exc)}


def map_file(path: str | Path, **options: Any) -> pd.DataFrame:
    """Identify one file; its rows (a row per segment × method) as a table.

    ``options`` are the keywords of :func:`rollid.io.read_records` (channel names,
    ``units``, ``ay_frame``, ``fs``, ``on_gap``, ...), of
    :func:`rollid.identify.identify_record` (``methods``, ``config``, ``rls``, ``smo``,
    ``k``, ``check``, ``offsets``, ``skew``, ...), of :func:`rollid.io.results_dict`
    (``settle``, ``J_xs``, ``m_s``), and ``imu_frame``, ``flip`` (as ``rollid identify
    --imu-frame``, ``--flip``), ``longest`` (only the longest segment) and ``tags`` (a mapping of
    extra string columns, e.g. ``{"vehicle": "A"}``; a ``date`` tag dates the drive).

    Whatever the file contains, this returns rows: a file that cannot be read is one
    ``error`` row, a segment that cannot be identified one ``error`` row for it.  It
    raises only for options it does not know (``TypeError``).  Pure: reads ``path``,
    writes nothing, keeps no state; picklable (a module-level function).
    """
    keys = _option_keys()
    unknown = sorted(set(options) - {*keys.read, *keys.identify, *_RESULT_KEYS, *_OWN_KEYS})
    if unknown:
        raise TypeError(f"map_file: unknown option(s) {', '.join(unknown)}")
    t0 = _time.perf_counter()
    from . import __version__

    tags = {str(k): (None if v is None else str(v))
            for k, v in dict(options.get("tags") or {}).items()}
    clash = sorted(set(tags) & set(COLUMNS))
    if clash:
        raise TypeError(f"map_file: tags may not be named like result columns: {clash}")
    src = os.path.abspath(os.fspath(path))
    base: dict[str, Any] = {"file": src, "rollid_version": __version__,
                            "options": options_key(options), **tags}
    rows: list[dict[str, Any]] = []
    try:
        base["file_size"], base["file_mtime_ns"] = file_stamp(src)
    except OSError:
        pass   # the reader names the problem
    try:
        base["file_date"] = file_date(src, tags)
    except (ValueError, TypeError) as exc:
        rows.append(_error_row(base, ValueError(f"{src}: tag 'date' is not a date: {exc}")))
    if not rows:
        rows = _identify_file(src, options, keys, base)
    elapsed = _time.perf_counter() - t0
    for r in rows:
        r["elapsed_s"] = elapsed
    return frame(rows, tuple(tags))


def _identify_file(src: str, options: Mapping[str, Any], keys: _Keys,
                   base: dict[str, Any]) -> list[dict[str, Any]]:
    from .identify import identify_record
    from .io import read_records, results_dict

    read_kw = {k: v for k, v in options.items() if k in keys.read}
    ident_kw = {k: v for k, v in options.items() if k in keys.identify}
    res_kw = {k: v for k, v in options.items() if k in _RESULT_KEYS}
    rows: list[dict[str, Any]] = []
    try:
        recs = read_records(src, **read_kw)
    except Exception as exc:   # a broken file is a row, never the end of the batch
        return [_error_row(base, exc)]
    if options.get("longest") and len(recs) > 1:
        recs = [max(recs, key=lambda r: r.duration)]
    for rec in recs:
        seg = {**base, "format": rec.meta.get("format"), "segment": rec.meta.get("segment", 0),
               "segments": rec.meta.get("segments", 1), "t_start": float(rec.t[0]),
               "t_end": float(rec.t[-1]), "n_samples": rec.n, "fs_Hz": rec.fs,
               "ay_frame": rec.ay_frame, "reference_roll_angle": rec.roll_angle is not None}
        try:
            if options.get("imu_frame") is not None or options.get("flip"):
                # the conversions identify uses, so that batch and identify agree
                from .io.orientation import apply_flips, apply_imu_frame

                rec = apply_flips(apply_imu_frame(rec, options.get("imu_frame")),
                                  options.get("flip"))
            ident = identify_record(rec, **ident_kw)
            data = results_dict(ident, **res_kw)
        except Exception as exc:
            rows.append(_error_row(seg, exc))
            continue
        rows.extend(_method_rows(seg, ident, data))
    return rows


def _method_rows(seg: Mapping[str, Any], ident: Any, data: Mapping[str, Any]
                 ) -> Iterator[dict[str, Any]]:
    figs = (data.get("identifiability") or {}).get("figures") or {}
    pre = (data.get("identifiability") or {}).get("preprocessing") or {}
    skew = pre.get("skew") or {}
    skew_s = (_f(skew.get("delay_s")) if skew.get("method") == "given"
              or skew.get("identifiable") else math.nan)
    for name, e in data["methods"].items():
        res = ident.methods[name]
        unc = dict(getattr(res, "uncertainty", None) or {})
        row = {**seg, "method": name, "status": "ok", "verdict": e.get("identifiable"),
               "model_used": e.get("model_used"), "valid": e.get("valid"),
               "skew_s": skew_s, "bank_mean_deg": _bank_mean_deg(ident)}
        for q in ("k1", "k2", "k", "f_n_Hz", "damping_ratio", "roll_gradient_deg_per_g",
                  "roll_gradient_used_deg_per_g"):
            row[q] = _f(e.get(q))
        for q in CI_QUANTITIES[:-1]:
            row[f"{q}_ci95_lo"], row[f"{q}_ci95_hi"] = _interval(
                e.get(f"{q}_ci95", unc.get(f"{q}_ci95")))
        # the used gradient's interval: the dynamic model's, or the static fit's
        g = "roll_gradient_used_deg_per_g"
        if e.get("model_used") == "dynamic":
            ci = e.get("roll_gradient_deg_per_g_ci95",
                       unc.get("roll_gradient_deg_per_g_ci95"))
        elif e.get("model_used") == "gradient":
            ci = figs.get("gradient_ci95_deg_per_g")
        else:
            ci = None
        row[f"{g}_ci95_lo"], row[f"{g}_ci95_hi"] = _interval(ci)
        err = e.get("errors") or {}
        fin = e.get("errors_final") or {}
        row.update({
            "max_abs_e_phi_deg": _f(err.get("max_abs_e_phi_deg")),
            "max_abs_e_phi_pct": _f(err.get("max_abs_e_phi_pct")),
            "rms_e_phi_deg": _f(err.get("rms_e_phi_deg")),
            "max_abs_e_phidot_deg_s": _f(err.get("max_abs_e_phidot_deg_s")),
            "max_abs_e_phi_final_deg": _f(fin.get("max_abs_e_phi_deg")),
            "rms_e_phi_final_deg": _f(fin.get("rms_e_phi_deg")),
        })
        yield row


# -- files ---------------------------------------------------------------------------------

def _is_measurement(p: Path) -> bool:
    from .io.formats import detect_format
    from .record import InputError

    if p.name.startswith(".") or p.name.endswith((".meta.json", ".info")):
        return False
    try:
        detect_format(p)
    except (InputError, OSError):
        return False
    return True


def expand_paths(specs: Iterable[str | Path], *, exclude: Iterable[str | Path] = ()
                 ) -> list[Path]:
    """Files named by ``specs``: files as given, glob patterns (``**`` recursive) and
    folders (every measurement file below them, by suffix; hidden files skipped), each once,
    in order; files of a folder or glob that are in ``exclude`` (e.g. the results table
    itself) are left out, a file named on its own never is.  A spec that matches
    nothing raises :class:`~rollid.record.InputError`."""
    from .record import InputError

    skip = {os.path.abspath(os.fspath(p)) for p in exclude}
    seen: dict[str, Path] = {}
    for spec in specs:
        s = os.fspath(spec)
        p = Path(s)
        named = False
        if p.is_dir():
            found = sorted(q for q in p.rglob("*") if q.is_file() and _is_measurement(q))
        elif p.exists():
            found, named = [p], True
        elif glob.has_magic(s):
            found = sorted(Path(q) for q in glob.glob(s, recursive=True)
                           if Path(q).is_file() and _is_measurement(Path(q)))
        else:
            raise InputError("no such file or folder", source=s)
        if not found:
            raise InputError("matches no measurement file", source=s)
        for q in found:
            a = os.path.abspath(q)
            # a file named on its own stays, even if excluded: the output check refuses it
            if (named or a not in skip) and a not in seen:
                seen[a] = Path(a)
    return list(seen.values())


def read_table(path: str | Path) -> pd.DataFrame:
    """A results table written by :func:`run_batch` (Parquet or CSV), with its dtypes."""
    path = Path(path)
    if path.name.lower().endswith((".csv", ".csv.gz")):
        df = pd.read_csv(path, dtype={c: "string" for c in COLUMNS
                                      if _DTYPES[c] == "string"}, keep_default_na=True)
    else:
        df = pd.read_parquet(path)
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        from .record import InputError

        raise InputError(f"not a rollid batch table (no column {', '.join(missing[:3])})",
                         source=str(path))
    tags = [c for c in df.columns if c not in _DTYPES]
    return frame(df.to_dict("records"), tags) if len(df) else frame([], tags)


def write_table_atomic(table: pd.DataFrame, path: str | Path) -> Path:
    """Write ``table`` as Parquet (units in the field metadata) or CSV / .csv.gz (plain
    column names; by suffix) with rollid's sidecar, through :func:`rollid.io.write_table`:
    a temporary file in the same folder moved into place, so a reader never sees a
    half-written table and an interruption leaves the previous one."""
    from .io import write_table

    path = Path(path)
    units = {c: u for c, u in _UNITS.items() if c in table.columns}
    write_table(path, table, units, {"what": "rollid batch results (docs/batch.md)"},
                csv_units="sidecar")
    return path


# -- running on dask -----------------------------------------------------------------------

#: The environment of every worker process of the local cluster: single-threaded BLAS,
#: OpenMP and numba (:data:`rollid.threads.SINGLE_THREADED`), one task at a time per
#: process (``open_client``).
WORKER_ENVIRON = dict(SINGLE_THREADED)

@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A ``dask.distributed`` client: on the cluster at ``scheduler`` (tcp://host:port),
    else on a new ``LocalCluster`` of ``workers`` single-threaded processes (default one
    per core), closed on exit."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        from .record import InputError

        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise InputError(f"cannot connect to the dask scheduler ({_one_line(exc)})",
                             source=scheduler) from None
        with client:
            yield client
        return
    import dask

    n = workers or os.cpu_count() or 1
    # One thread per process: the numba kernels and numpy hold the GIL for a file's work,
    # and a BLAS or numba thread pool per worker would put n × cores threads on n cores
    # (oversubscription: on 2 cores the compute inside tasks grew by a fifth). The pools
    # read these variables when numpy/numba are imported, so they are set before each
    # worker process is spawned (dask's pre-spawn environment, kept for restarts);
    # whatever else the user's dask configuration puts there is kept.
    pre_spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}),
                 **WORKER_ENVIRON}
    # no dashboard; the scheduler's small HTTP server on a free port, not 8787 (taken by
    # any other cluster on the machine, which would print a warning)
    with dask.config.set({"distributed.nanny.pre-spawn-environ": pre_spawn}), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                         dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                         silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client


def _map_task(path: str, options: dict[str, Any]) -> pd.DataFrame:
    return map_file(path, **options)


@dataclass
class BatchSummary:
    """What a batch did: files ok / failed / skipped, rows, samples and time."""

    files: int = 0
    ok: int = 0
    failed: int = 0
    skipped: int = 0
    rows: int = 0
    samples: int = 0
    seconds: float = 0.0
    failures: list[str] = field(default_factory=list)

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else math.nan


def _unchanged(previous: pd.DataFrame | None, jobs: list[tuple[str, dict[str, Any]]]
               ) -> set[str]:
    """The files of ``jobs`` whose rows in ``previous`` have the same size, mtime and
    options (and did not die with their worker)."""
    if previous is None or not len(previous):
        return set()
    keep: set[str] = set()
    prev = {f: g for f, g in previous.groupby("file", sort=False)}
    for path, opts in jobs:
        g = prev.get(path)
        if g is None:
            continue
        try:
            size, mtime = file_stamp(path)
        except OSError:
            continue
        same = ((g["file_size"] == size) & (g["file_mtime_ns"] == mtime)
                & (g["options"] == options_key(opts))).fillna(False)
        lost = g["error_type"].isin(["KilledWorker", "CancelledError", "CommClosedError"])
        if bool(same.all()) and not bool(lost.fillna(False).any()):
            keep.add(path)
    return keep


def run_batch(
    paths: Sequence[str | Path],
    options: Mapping[str, Any] | None = None,
    *,
    client: Any = None,
    per_file: Mapping[str, Mapping[str, Any]] | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    checkpoint_s: float = 60.0,
    progress: Callable[[int, int, int], None] | None = None,
) -> tuple[pd.DataFrame, BatchSummary]:
    """Identify every file of ``paths`` on ``client`` (a dask.distributed Client; default a
    LocalCluster for the duration); return the results table and the summary.

    ``options`` apply to every file, ``per_file`` (absolute path -> options) adds to them
    per file.  With ``out`` the table is written there atomically at the end and every
    ``checkpoint_s`` seconds meanwhile; with ``resume`` the rows already in ``out`` of
    files unchanged since (size, mtime, options) are kept and those files not run again.
    ``progress(done, total, failed)`` is called as files finish.
    """
    t0 = _time.perf_counter()
    options = dict(options or {})
    jobs = []
    for p in paths:
        a = os.path.abspath(os.fspath(p))
        jobs.append((a, {**options, **dict((per_file or {}).get(a, {}))}))
    previous = None
    if resume and out is not None and Path(out).exists():
        previous = read_table(out)
    skip = _unchanged(previous, jobs)
    kept = (previous[previous["file"].isin(skip)] if previous is not None
            else frame([]))
    todo = [(p, o) for p, o in jobs if p not in skip]
    summary = BatchSummary(files=len(jobs), skipped=len(skip))
    parts: list[pd.DataFrame] = [kept] if len(kept) else []

    def table() -> pd.DataFrame:
        return _concat(parts)

    if todo:
        with contextlib.ExitStack() as stack:
            if client is None:
                client = stack.enter_context(open_client())
            _collect(client, todo, parts, summary, out, table, checkpoint_s, progress)
    result = table()
    if out is not None:
        write_table_atomic(result, out)
    summary.rows = len(result)
    new = result[~result["file"].isin(skip) & (result["status"] == "ok")]
    seg = new.drop_duplicates(["file", "segment"])
    summary.samples = int(seg["n_samples"].fillna(0).sum())
    summary.seconds = _time.perf_counter() - t0
    return result, summary


def _concat(parts: list[pd.DataFrame]) -> pd.DataFrame:
    parts = [p for p in parts if len(p)]
    if not parts:
        return frame([])
    df = pd.concat(parts, ignore_index=True)
    tags = [c for c in df.columns if c not in _DTYPES]
    for c in tags:
        df[c] = df[c].astype("string")
    return df[[*COLUMNS, *tags]]


def _collect(client: Any, todo: list[tuple[str, dict[str, Any]]], parts: list[pd.DataFrame],
             summary: BatchSummary, out: str | Path | None, table: Callable[[], pd.DataFrame],
             checkpoint_s: float, progress: Callable[[int, int, int], None] | None) -> None:
    from distributed import as_completed

    futures = {}
    for path, opts in todo:
        fut = client.submit(_map_task, path, opts, pure=False)
        futures[fut] = (path, opts)
    done = 0
    last = _time.perf_counter()
    for fut in as_completed(futures):
        path, opts = futures[fut]
        try:
            df = fut.result()
        except Exception as exc:   # the worker died (segfault, memory): one error row
            df = frame([_error_row({"file": path, "options": options_key(opts)}, exc)])
        fut.release()
        parts.append(df)
        done += 1
        if (df["status"] == "error").any():
            summary.failed += 1
            summary.failures.append(str(df.loc[df["status"] == "error", "error"].iloc[0]))
        else:
            summary.ok += 1
        if progress:
            progress(done, len(todo), summary.failed)
        if out is not None and _time.perf_counter() - last > checkpoint_s:
            write_table_atomic(table(), out)
            last = _time.perf_counter()


# -- fingerprint ---------------------------------------------------------------------------

#: The quantities of a fingerprint: (result column, rows it is taken from).
FINGERPRINT = (("roll_gradient_used_deg_per_g", ("dynamic", "gradient")),
               ("f_n_Hz", ("dynamic",)), ("damping_ratio", ("dynamic",)))
#: A drive is an outlier when it lies further than this many (robust) standard deviations
#: from its vehicle's median, its own interval included.
OUTLIER_Z = 3.0


def _wmedian(x: np.ndarray, w: np.ndarray) -> float:
    o = np.argsort(x)
    x, w = x[o], w[o]
    c = np.cumsum(w)
    half = 0.5 * c[-1]
    i = int(np.searchsorted(c, half))
    # an even split between two values gives their midpoint, as np.median does
    if i + 1 < x.size and math.isclose(c[i], half, rel_tol=1e-12):
        return 0.5 * float(x[i] + x[i + 1])
    return float(x[i])


def group_keys(table: pd.DataFrame, group_by: str) -> pd.Series:
    """The group (vehicle) of each row: the column ``group_by`` if the table has one, else
    the regular expression ``group_by`` searched in the file path (its group named
    ``vehicle``, else its first group, else the whole match; no match: empty)."""
    if group_by in table.columns:
        return table[group_by].astype("string")
    try:
        rx = re.compile(group_by)
    except re.error as exc:
        from .record import InputError

        raise InputError(f"--group-by '{group_by}' is neither a column of the table nor a "
                         f"regular expression ({exc})") from None

    def key(path: Any) -> Any:
        m = rx.search(str(path))
        if m is None:
            return pd.NA
        if "vehicle" in rx.groupindex:
            return m.group("vehicle")
        return m.group(1) if rx.groups else m.group(0)

    return table["file"].map(key).astype("string")


def fingerprint(table: pd.DataFrame, group_by: str) -> pd.DataFrame:
    """Per group (vehicle) and method: median and spread of the roll gradient, f_n and ζ
    over its drives that were judged dynamic/gradient, the outlier drives and the drift.

    Weights are 1/σ² (σ from the 95 % interval) when every drive of a quantity has an
    interval, else equal.  Spread is the robust standard deviation (1.4826 × weighted
    median absolute deviation).  An outlier lies more than :data:`OUTLIER_Z` × √(spread² +
    σ²) from the median.  Drift is the weighted least-squares slope over the drives' dates
    (per year, with its 95 % interval) when they span at least two dates.
    """
    t = table.assign(_group=group_keys(table, group_by))
    t = t[t["_group"].notna() & (t["status"] == "ok")]
    out = []
    for (g, method), rows in t.groupby(["_group", "method"], sort=True):
        rec: dict[str, Any] = {"group": g, "method": method,
                               "files": int(rows["file"].nunique()),
                               "segments": int(len(rows)),
                               "dynamic": int((rows["model_used"] == "dynamic").sum()),
                               "gradient": int((rows["model_used"] == "gradient").sum()),
                               "date_first": rows["file_date"].min(),
                               "date_last": rows["file_date"].max()}
        for q, kinds in FINGERPRINT:
            rec.update(_stats(rows[rows["model_used"].isin(kinds)], q))
        out.append(rec)
    df = pd.DataFrame(out)
    if not len(df):
        return df
    for c in ("group", "method"):
        df[c] = df[c].astype("string")
    return df


def _stats(rows: pd.DataFrame, q: str) -> dict[str, Any]:
    x = rows[q].to_numpy(dtype=float)
    lo = rows[f"{q}_ci95_lo"].to_numpy(dtype=float) if f"{q}_ci95_lo" in rows else None
    hi = rows[f"{q}_ci95_hi"].to_numpy(dtype=float) if f"{q}_ci95_hi" in rows else None
    ok = np.isfinite(x)
    x = x[ok]
    sd = ((hi - lo) / (2 * 1.959964))[ok] if lo is not None else np.full(x.size, np.nan)
    weighted = bool(x.size) and bool(np.all(np.isfinite(sd) & (sd > 0)))
    w = 1.0 / sd**2 if weighted else np.ones(x.size)
    names = [f"{Path(f).name}#{s}" for f, s in zip(rows["file"][ok], rows["segment"][ok],
                                                   strict=True)]
    r: dict[str, Any] = {f"{q}_n": int(x.size), f"{q}_weighted": weighted,
                         f"{q}_median": math.nan, f"{q}_spread": math.nan,
                         f"{q}_outliers": "", f"{q}_drift_per_year": math.nan,
                         f"{q}_drift_ci95_lo": math.nan, f"{q}_drift_ci95_hi": math.nan}
    if not x.size:
        return r
    med = _wmedian(x, w)
    r[f"{q}_median"] = med
    if x.size < 2:
        return r
    spread = 1.4826 * _wmedian(np.abs(x - med), w)
    r[f"{q}_spread"] = spread
    if x.size >= 3:
        s_i = np.where(np.isfinite(sd), sd, 0.0)
        den = np.sqrt(spread**2 + s_i**2)
        dev = np.abs(x - med)
        # no spread at all (most drives identical): any other value stands out
        z = np.divide(dev, den, out=np.where(dev > 0, np.inf, 0.0), where=den > 0)
        r[f"{q}_outliers"] = "; ".join(
            f"{n} ({v:.4g})" for n, v, zz in zip(names, x, z, strict=True) if zz > OUTLIER_Z)
    dates = rows["file_date"][ok]
    if dates.notna().sum() >= 3 and dates.dropna().nunique() >= 2:
        d = dates.notna().to_numpy()
        days = ((dates[d] - dates[d].min()).dt.total_seconds() / 86400.0).to_numpy()
        slope, se = _wls_slope(days, x[d], w[d])
        r[f"{q}_drift_per_year"] = 365.25 * slope
        r[f"{q}_drift_ci95_lo"] = 365.25 * (slope - 1.959964 * se)
        r[f"{q}_drift_ci95_hi"] = 365.25 * (slope + 1.959964 * se)
    return r


def _wls_slope(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Slope of the weighted least-squares line and its standard error (from the scatter
    about the line, so a too-small interval does not make the drift look certain)."""
    sw = w.sum()
    xm, ym = (w * x).sum() / sw, (w * y).sum() / sw
    sxx = (w * (x - xm) ** 2).sum()
    if not sxx > 0:
        return math.nan, math.nan
    slope = float((w * (x - xm) * (y - ym)).sum() / sxx)
    n = x.size
    if n < 3:
        return slope, math.nan
    resid = y - ym - slope * (x - xm)
    s2 = float((w * resid**2).sum() / (n - 2))
    return slope, math.sqrt(s2 / sxx)
