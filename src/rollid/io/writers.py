"""Tables and results out: CSV (.csv, .csv.gz), Parquet, MDF4/MDF3, JSON.

Units go into the file where the format has a place for them: MDF channel
units, Parquet field metadata (``unit``) plus a ``rollid.units`` schema entry,
CSV header cells ``"name [unit]"`` (or, for files whose column names are fixed,
only the sidecar).  Free-form metadata always goes beside the file as
``<file>.meta.json``, together with the units, so that any reader finds them.
"""

from __future__ import annotations

import dataclasses
import gzip
import io
import json
import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model import RollModel
from ..result import Identification
from ..uncertainty import CI_KEYS
from .safe_write import AtomicWrite, OutputError, write_text

__all__ = ["RESULTS_SCHEMA", "jsonable", "results_dict", "results_document", "series_columns",
           "series_table", "write_results", "write_table"]

_TIME_COLUMNS = ("t", "time", "Time")
#: Rows per block written to CSV and Parquet: a table given as columns is never copied
#: into one frame (a 1 h series file at 1 kHz is 28 columns × 29 MB).
BLOCK_ROWS = 1 << 16

if TYPE_CHECKING:
    import pandas as pd

    Table = pd.DataFrame | Mapping[str, np.ndarray]


def _is_frame(table: Any) -> bool:
    # pandas is imported only where a frame is made (40 MB resident; `rollid identify`
    # without --series never needs it): a table that is a DataFrame has imported it
    pd_ = sys.modules.get("pandas")
    return pd_ is not None and isinstance(table, pd_.DataFrame)


def _columns(table: Table) -> list[str]:
    return [str(c) for c in (table.columns if _is_frame(table) else table)]


def _n_rows(table: Table) -> int:
    if _is_frame(table):
        return len(table)
    sizes = {int(np.asarray(v).shape[0]) for v in table.values()}
    if len(sizes) > 1:
        raise ValueError(f"columns of different lengths: {sorted(sizes)}")
    return sizes.pop() if sizes else 0


def _blocks(table: Table, rows: int = BLOCK_ROWS):
    """The table as frames of at most ``rows`` rows (views where it can)."""
    import pandas as pd

    n = _n_rows(table)
    for i in range(0, max(n, 1), rows):
        if _is_frame(table):
            yield table.iloc[i:i + rows]
        else:
            yield pd.DataFrame({c: np.asarray(v)[i:i + rows] for c, v in table.items()})


def _version() -> str:
    from .. import __version__

    return __version__


def jsonable(obj: Any) -> Any:
    """``obj`` made JSON-safe: NaN/inf -> None, numpy -> Python, dataclasses -> dicts."""
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, str) or obj is None:
        return obj
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(dataclasses.asdict(obj))
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, list | tuple | set):
        return [jsonable(v) for v in obj]
    return str(obj)


def _meta_path(path: Path) -> Path:
    return path.with_name(path.name + ".meta.json")


def table_format(path: str | Path) -> str:
    """The format :func:`write_table` writes ``path`` in ("csv", "parquet", "mdf4", "mdf3"),
    by suffix; a ``ValueError`` for any other suffix."""
    path = Path(path)
    name = path.name.lower()
    if name.endswith((".csv", ".csv.gz")):
        return "csv"
    if name.endswith((".parquet", ".pq")):
        return "parquet"
    if name.endswith((".mf4", ".mdf")):
        return "mdf4"
    if name.endswith((".mf3", ".dat")):
        return "mdf3"
    raise OutputError(path, "cannot write this format; use .csv, .csv.gz, .parquet, .mf4 "
                      "(MDF 4.10) or .mf3/.dat (MDF 3.30)")


def write_table(
    path: str | Path,
    table: Table,
    units: Mapping[str, str],
    metadata: Mapping[str, Any] | None = None,
    *,
    time: str | None = None,
    csv_units: str = "header",
) -> list[Path]:
    """Write ``table`` with its units, format by suffix; return the files written.

    Parameters
    ----------
    path : ``.csv``/``.csv.gz`` (units in the header as ``name [unit]``), ``.parquet``
        (units in the field metadata), ``.mf4``/``.mdf`` (MDF 4.10) or ``.mf3``/``.dat``
        (MDF 3.30) with the units on the channels.
    table : one column per channel (a DataFrame, or a mapping of equal-length arrays,
        written block by block without being copied into one frame); values written as
        they are (convert first).
    units : column -> unit string (columns without one are written without).
    metadata : anything JSON-able, written to ``<path>.meta.json`` with the units.
    time : the time column for MDF (default the first of t, time, Time).
    csv_units : "header" (``ay [m/s^2]``) or "sidecar" (plain column names, units
        only in the .meta.json, which :func:`rollid.io.read_records` also reads).
    """
    path = Path(path)
    kind = table_format(path)
    if csv_units not in ("header", "sidecar"):
        raise OutputError(path, f"csv_units must be 'header' or 'sidecar', not {csv_units!r}")
    units = {str(k): str(v) for k, v in units.items() if v}
    unknown = sorted(set(units) - set(_columns(table)))
    if unknown:
        raise OutputError(path, f"units given for columns not in the table: {unknown}")
    side = _meta_path(path)
    # Each file goes to a temporary beside it and is moved into place only when both are
    # complete: an interrupt or a full disk leaves the previous pair as it was.
    with AtomicWrite() as tx:
        tmp = tx.file(path)
        if kind == "csv":
            header = _columns(table)
            if csv_units == "header":
                header = [f"{c} [{units[c]}]" if c in units else c for c in header]
            _write_csv(tmp, table, header, path.name)
        elif kind == "parquet":
            _write_parquet(tmp, table, units, metadata)
        else:
            _write_mdf(path, tmp, table, units, metadata, time,
                       "4.10" if kind == "mdf4" else "3.30", tx)
        size = os.stat(tmp).st_size
        tx.file(side).write_text(json.dumps(jsonable({
            # the mark by which a rerun knows it may replace this file (rollid.io.safe_write)
            "written_by": f"rollid {_version()}",
            "file": path.name,
            "bytes": size,
            "format": kind,
            "columns": _columns(table),
            "units": units,
            "metadata": dict(metadata or {}),
        }), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return [path, side]


def _write_csv(tmp: Path, table: Table, header: list[str], name: str) -> None:
    def rows(text) -> None:
        # repr-precision floats: reading the file back gives the same float64 values
        for i, block in enumerate(_blocks(table)):
            block.to_csv(text, index=False, float_format=None, header=header if i == 0
                         else False)

    if not name.lower().endswith(".gz"):
        with open(tmp, "w", encoding="utf-8", newline="") as text:
            rows(text)
        return
    # gzip keeps a file name in its header: the final one, not the temporary's.
    with open(tmp, "wb") as raw, gzip.GzipFile(filename=name[:-3], mode="wb",
                                               fileobj=raw) as gz, \
            io.TextIOWrapper(gz, encoding="utf-8", newline="") as text:
        rows(text)


def _write_parquet(path: Path, table: Table, units: dict[str, str],
                   metadata: Mapping[str, Any] | None) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    writer = None
    try:
        for block in _blocks(table):
            tab = pa.Table.from_pandas(block, preserve_index=False)
            if writer is None:
                fields = [f.with_metadata({"unit": units[f.name]}) if f.name in units else f
                          for f in tab.schema]
                schema = pa.schema(fields, metadata={
                    **(tab.schema.metadata or {}),
                    b"rollid.units": json.dumps(units).encode(),
                    b"rollid.metadata": json.dumps(jsonable(dict(metadata or {}))).encode(),
                })
                writer = pq.ParquetWriter(path, schema)
            writer.write_table(tab.cast(schema))
    finally:
        if writer is not None:
            writer.close()


def _write_mdf(path: Path, tmp: Path, table: pd.DataFrame, units: dict[str, str],
               metadata: Mapping[str, Any] | None, time: str | None, version: str,
               tx: AtomicWrite) -> None:
    from asammdf import MDF, Signal

    cols = _columns(table)
    tcol = time or next((c for c in _TIME_COLUMNS if c in cols), None)
    if tcol is None or tcol not in cols:
        raise OutputError(path, f"MDF needs a time column (one of {', '.join(_TIME_COLUMNS)}, "
                                "or pass time=)")
    t = np.asarray(table[tcol], dtype=np.float64)
    if units.get(tcol, "s") != "s":
        raise OutputError(path, f"the MDF master time must be in s, not {units[tcol]}")
    sigs = [Signal(samples=np.asarray(table[c], dtype=np.float64), timestamps=t, name=c,
                   unit=units.get(c, "")) for c in cols if c != tcol]
    mdf = MDF(version=version)
    comment = json.dumps(jsonable(dict(metadata or {})))[:4000]
    mdf.append(sigs, comment="rollid" if version < "4" else comment)
    # asammdf picks the suffix by version (.mdf for MDF3, .mf4 for MDF4); keep ours.
    for other in (".mf4", ".mdf"):
        tx.also_remove(tmp.with_suffix(other))
    try:
        saved = Path(mdf.save(str(tmp), overwrite=True))
    finally:
        mdf.close()
    if saved.resolve() != tmp.resolve():
        os.replace(saved, tmp)


# -- identification results -------------------------------------------------------------

def model_values(m: RollModel | None) -> dict[str, Any]:
    """A model's parameters and characteristic values under the JSON keys (``None`` each
    when there is no model)."""
    keys = ("k1", "k2", "k", "f_n_Hz", "damping_ratio", "roll_gradient_deg_per_g",
            "roll_gradient_deg_per_ms2", "gain_1Hz_deg_per_g", "phase_1Hz_deg",
            "response_time_90_s", "overshoot")
    if m is None:
        return dict.fromkeys(keys)
    _, phase = m.gain_phase(1.0)
    si = m.step_info()
    return {
        "k1": m.k1, "k2": m.k2, "k": m.k,
        "f_n_Hz": m.natural_frequency_hz,
        "damping_ratio": m.damping_ratio,
        "roll_gradient_deg_per_g": m.roll_gradient_deg_per_g,
        "roll_gradient_deg_per_ms2": m.roll_gradient_deg_per_ms2,
        "gain_1Hz_deg_per_g": float(m.gain_deg_per_g(1.0)),
        "phase_1Hz_deg": float(phase),
        "response_time_90_s": si.response_time,
        "overshoot": si.overshoot,
    }


#: Name and version of the JSON layout (``src/rollid/schemas/results.schema.json``).
RESULTS_SCHEMA = "rollid-results/1"


def results_dict(
    identification: Identification,
    *,
    settle: float | None = None,
    J_xs: float | None = None,
    m_s: float | None = None,
) -> dict[str, Any]:
    """One record's identification as plain data: the record's description and, per
    method, the parameters, characteristic values, validity, where the numbers come from
    and (with a reference roll angle) the error figures of :func:`rollid.scores.scores`.

    ``settle`` [s after the record's start] is where every error window begins; default
    :meth:`rollid.result.MethodResult.error_start`.  ``J_xs`` [kg·m²] (and ``m_s`` [kg])
    add the physical values.  Keys are the same for every record (``None`` where a
    figure is not formed); :func:`results_document` wraps one or many for a file.
    """
    from ..scores import ERROR_WINDOW, scores, settle_offset

    rec = identification.record
    t_from = settle_offset(identification, settle)
    figures = scores(identification, t_from)
    methods: dict[str, Any] = {}
    for name, res in identification.methods.items():
        vals = model_values(res.model)
        sc = figures[name]
        entry: dict[str, Any] = {
            "method": res.method, "config": res.config, "valid": bool(res.valid),
            "reasons": list(res.reasons), "identifiable": res.identifiable,
            "model_used": res.model_used,
            "roll_gradient_used_deg_per_g": res.gradient_deg_per_g, **vals,
            "settle_s": dict(res.settle), "settle_time_s": res.settle_time,
            "k_source": _k_source(res),
            "roll_angle_used": {"model_used": sc.used.model_used,
                                "description": sc.used.description,
                                "series": None if sc.used.series is None
                                else f"{sc.used.series}_{name}",
                                "errors": None if sc.final is None else sc.final.as_dict()},
            "physical": None,
            "errors": None if sc.online is None else sc.online.as_dict(),
            "errors_online_valid": sc.online_valid,
            "errors_fused": None if sc.fused is None else sc.fused.as_dict(),
            "errors_final": None if sc.final is None else sc.final.as_dict(),
            "roll_rate_residual": {"t_from_s": sc.residual_from,
                                   "max_abs_deg_s": sc.roll_rate_residual_dps},
            "notes": list(sc.notes),
        }
        # 95 % intervals of the figures above (rollid.uncertainty), null where none
        unc = res.uncertainty or {}
        for key in CI_KEYS:
            entry[f"{key}_ci95"] = unc.get(f"{key}_ci95")
        entry["uncertainty_basis"] = unc.get("basis")
        if res.model is not None and J_xs is not None:
            entry["physical"] = dataclasses.asdict(res.model.physical(J_xs, m_s))
        entry["diagnostics"] = res.diagnostics
        methods[name] = entry
    meta = rec.meta
    return jsonable({
        "rollid_version": _version(),
        "source": rec.source,
        "record": {
            "format": meta.get("format"), "segment": meta.get("segment", 0),
            "segments": meta.get("segments", 1), "t_start_s": float(rec.t[0]),
            "t_end_s": float(rec.t[-1]), "duration_s": rec.duration, "fs_Hz": rec.fs,
            "n_samples": rec.n, "ay_frame": rec.ay_frame, "channels": rec.channels,
            "units_read": rec.units, "reference_roll_angle": rec.roll_angle is not None,
            "notes": meta.get("notes", []), "warnings": meta.get("warnings", []),
        },
        "units": {"k1": "1/s^2", "k2": "1/s", "k": "rad/m", "f_n_Hz": "Hz",
                  "errors": "deg, %, deg/s", "physical": "N*m/rad, N*m*s/rad, kg*m, m",
                  "time": "s, as in the record (t_start_s is its first sample)"},
        "error_window": ERROR_WINDOW if settle is None
        else f"every error window from {settle:g} s after the record start (--settle)",
        "identifiability": identification.identifiability,
        "road": _road_dict(identification),
        "preprocessing_notes": list(identification.notes),
        "methods": methods,
    })


def _road_dict(identification: Identification) -> dict[str, Any] | None:
    """Roll to the horizontal and bank, and (with a reference to the horizontal) its error
    figures from :func:`rollid.scores.road_scores`, the one definition."""
    from ..scores import ROAD_ERROR_WINDOW, road_scores

    road = identification.road
    if road is None:
        return None
    out: dict[str, Any] = dict(road.as_dict())
    ef = road_scores(identification)
    out["roll_angle_abs_vs_reference"] = None if ef is None else {
        **ef.as_dict(), "window": ROAD_ERROR_WINDOW}
    return out


def _k_source(res: Any) -> str | None:
    """Where the observer's k came from, in words (``None`` for methods that estimate it)."""
    src = res.diagnostics.get("k_source")
    if src == "rls" and not np.isfinite(np.asarray(res.k, dtype=float)).any():
        return "none: Method 1 had no estimate to take k from (the observer did not run)"
    return {"rls": "Method 1's final estimate over the whole record (not causal)",
            "rls-online": "Method 1's estimate as it evolved (causal)",
            "user": "given by the user"}.get(src, src)


def results_document(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The JSON file's content for one record or many: always a list of records."""
    return {"schema": RESULTS_SCHEMA, "rollid_version": _version(), "results": list(results)}


def series_table(identification: Identification) -> tuple[pd.DataFrame, dict[str, str]]:
    """Time series of an identification as a table with SI units (:func:`series_columns`
    as one DataFrame)."""
    import pandas as pd

    cols, units = series_columns(identification)
    return pd.DataFrame(cols), units


def series_columns(identification: Identification) -> tuple[dict[str, np.ndarray],
                                                            dict[str, str]]:
    """Time series of an identification as columns (arrays, not copied) with SI units.

    Columns: ``t`` [s]; the measured ``ay`` [m/s^2], ``roll_rate`` [rad/s] and, if
    present, ``roll_angle_ref`` [rad]; with speed and yaw rate ``roll_angle_abs`` (roll
    to the horizontal) and ``bank_angle`` (road bank) [rad]; per method m: ``roll_angle_m`` (online,
    causal), ``roll_angle_final_m`` (re-simulated with the final model) and
    ``roll_angle_fused_m`` (online, fused with the measured roll rate) [rad],
    ``roll_rate_m``, ``roll_rate_final_m`` [rad/s] and the parameter histories
    ``k1_m`` [1/s^2], ``k2_m`` [1/s], ``k_m`` [rad/m].  Methods run at another rate
    than the record are interpolated onto the record's time base.
    """
    rec = identification.record
    t = rec.t
    cols: dict[str, np.ndarray] = {"t": t, "ay": rec.ay, "roll_rate": rec.roll_rate}
    units = {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"}
    if rec.roll_angle is not None:
        cols["roll_angle_ref"] = rec.roll_angle
        units["roll_angle_ref"] = "rad"
    if identification.road is not None:
        # roll to the horizontal (what an INS reports) and the road's bank
        cols["roll_angle_abs"] = identification.road.roll_horizontal
        cols["bank_angle"] = identification.road.bank
        units["roll_angle_abs"] = units["bank_angle"] = "rad"
    for name, res in identification.methods.items():
        same = res.t is t or (res.t.size == t.size and np.allclose(res.t, t, rtol=0,
                                                                    atol=1e-9))
        for key, unit in (("roll_angle", "rad"), ("roll_angle_final", "rad"),
                          ("roll_angle_fused", "rad"),
                          ("roll_rate", "rad/s"), ("roll_rate_final", "rad/s"),
                          ("k1", "1/s^2"), ("k2", "1/s"), ("k", "rad/m")):
            val = getattr(res, key)
            y = (np.broadcast_to(np.nan, res.t.shape) if val is None
                 else np.asarray(val, dtype=np.float64))
            if not same:
                y = np.interp(t, res.t, y, left=np.nan, right=np.nan)
            cols[f"{key}_{name}"] = y
            units[f"{key}_{name}"] = unit
    return cols, units


def write_results(
    identification: Identification,
    json_path: str | Path | None = None,
    series_path: str | Path | None = None,
    *,
    settle: float | None = None,
    J_xs: float | None = None,
    m_s: float | None = None,
) -> list[Path]:
    """Write the results as JSON (:func:`results_dict`) and/or the time series
    (:func:`series_table`; CSV, .csv.gz or Parquet, column names as documented,
    units in the Parquet schema or the ``.meta.json`` beside a CSV).  Returns the
    files written."""
    written: list[Path] = []
    data = results_dict(identification, settle=settle, J_xs=J_xs, m_s=m_s)
    if json_path is not None:
        written.append(write_text(json_path, json.dumps(results_document([data]), indent=2,
                                                        allow_nan=False) + "\n"))
    if series_path is not None:
        p = Path(series_path)
        if table_format(p) not in ("csv", "parquet"):
            raise OutputError(p, "the series file must be .csv, .csv.gz or .parquet")
        cols, units = series_columns(identification)
        written += write_table(p, cols, units, {"source": data["source"],
                                                  "record": data["record"]},
                               csv_units="sidecar")
    return written
