"""File formats: each reader turns a file into :class:`RawData`, nothing more.

:class:`RawData` is the raw file's view: channel names, the unit each channel
carries in the file (if any), the raw samples and, where the format has one,
each channel's own time base (MDF groups, multi-rate MAT files).  Choosing
channels, units, resampling and checking happen later, in :mod:`.reader`, the
same way for every format.  Files are opened read-only and never modified.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..record import InputError

__all__ = ["FORMATS", "RawData", "detect_format", "open_raw"]


@dataclass
class RawData:
    """The channels of one file, as stored.

    names : every channel, in file order.
    units : channel -> unit string found in the file (absent when the file has none).
    loader : channel -> raw samples (1-D float array, NaN for empty cells).
    time_of : channel -> its own time stamps [s] where the format defines them
        (MDF masters); ``None`` for table formats, where a time column is chosen.
    time_candidates : for formats with per-channel lengths (MAT), channel -> the
        names of time vectors that have its length.
    notes : what the format reader did worth saying.
    """

    source: str
    format: str
    names: list[str]
    units: dict[str, str]
    loader: Callable[[str], np.ndarray]
    time_of: Callable[[str], np.ndarray] | None = None
    time_candidates: dict[str, list[str]] | None = None
    lengths: dict[str, int] | None = None
    notes: list[str] = field(default_factory=list)

    def values(self, name: str) -> np.ndarray:
        return self.loader(name)


# -- format detection ---------------------------------------------------------

FORMATS = ("csv", "parquet", "mdf", "erg", "mat")
_SUFFIXES = {
    ".csv": "csv", ".tsv": "csv", ".txt": "csv", ".dat.csv": "csv",
    ".csv.gz": "csv", ".tsv.gz": "csv", ".txt.gz": "csv",
    ".parquet": "parquet", ".pq": "parquet",
    ".mf4": "mdf", ".mdf": "mdf", ".mf3": "mdf", ".dat": "mdf",
    ".erg": "erg",
    ".mat": "mat",
}


def detect_format(path: Path) -> str:
    """The format of ``path`` from its suffix (and magic bytes where ambiguous)."""
    name = path.name.lower()
    for suffix in sorted(_SUFFIXES, key=len, reverse=True):
        if name.endswith(suffix):
            fmt = _SUFFIXES[suffix]
            if fmt == "mdf" and suffix == ".dat":
                with path.open("rb") as fh:
                    if not fh.read(8).startswith(b"MDF"):
                        raise InputError("unknown format: a .dat file that is not MDF "
                                         f"(known formats: {', '.join(FORMATS)})",
                                         source=str(path))
            return fmt
    raise InputError(f"unknown format '{path.suffix or path.name}'; known suffixes: "
                     f"{', '.join(sorted(_SUFFIXES))}", source=str(path))


def open_raw(path: str | Path) -> RawData:
    """Open ``path`` read-only as :class:`RawData` (format from the suffix)."""
    p = Path(path)
    if not p.exists():
        raise InputError("file not found", source=str(p))
    if p.is_dir():
        raise InputError("is a directory, not a measurement file", source=str(p))
    fmt = detect_format(p)
    reader = {"csv": _read_csv, "parquet": _read_parquet, "mdf": _read_mdf, "erg": _read_erg,
              "mat": _read_mat}[fmt]
    try:
        raw = reader(p)
    except InputError:
        raise
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot be read as {fmt.upper()} ({type(exc).__name__}: {exc})",
                         source=str(p)) from None
    _apply_sidecar_units(p, raw)
    return raw


def _apply_sidecar_units(path: Path, raw: RawData) -> None:
    """Units from ``<file>.meta.json`` (written by :func:`rollid.io.write_table`)."""
    side = path.with_name(path.name + ".meta.json")
    if not side.exists():
        return
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raw.notes.append(f"ignored unreadable sidecar {side.name}")
        return
    units = meta.get("units") if isinstance(meta, dict) else None
    if isinstance(units, dict):
        used = 0
        for name, unit in units.items():
            if name in raw.names and name not in raw.units and isinstance(unit, str) and unit:
                raw.units[name] = unit
                used += 1
        if used:
            raw.notes.append(f"units of {used} channel(s) from {side.name}")


# -- CSV ------------------------------------------------------------------------

def _open_text(path: Path) -> str:
    data = path.read_bytes()
    if path.name.lower().endswith(".gz"):
        data = gzip.decompress(data)
    for enc in ("utf-8-sig", "cp1252", "latin-1"):
        try:
            return data.decode(enc)
        except UnicodeDecodeError:
            continue
    raise InputError("cannot decode the text", source=str(path))  # pragma: no cover


def _is_number(s: str, decimal: str) -> bool:
    s = s.strip().strip('"')
    if not s:
        return True  # an empty cell is a missing number, not text
    if decimal == ",":
        s = s.replace(",", ".")
    try:
        float(s)
    except ValueError:
        return s.lower() in ("nan", "na", "n/a", "inf", "-inf")
    return True


def _read_csv(path: Path) -> RawData:
    import pandas as pd

    text = _open_text(path)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError("empty file (no header, no data)", source=str(path))
    head = lines[0]
    # The separator is the most frequent candidate in the header line.
    sep = max([",", ";", "\t", "|"], key=head.count)
    if head.count(sep) == 0:
        sep = r"\s+"
    # Semicolon files from European locales write decimal commas.
    decimal = "."
    if sep == ";" and len(lines) > 1 and re.search(r"\d,\d", lines[-1]):
        decimal = ","
    split = (lambda s: s.split()) if sep == r"\s+" else (lambda s: s.split(sep))
    cols = [c.strip().strip('"') for c in split(head)]
    if len(set(cols)) != len(cols):
        dup = sorted({c for c in cols if cols.count(c) > 1})
        raise InputError(f"duplicate column names: {', '.join(dup)}", source=str(path))
    # A second header row of units ("s", "m/s^2", ...) is a common DAQ export.
    unit_row: list[str] | None = None
    if len(lines) > 2:
        second = [c.strip().strip('"') for c in split(lines[1])]
        if len(second) == len(cols) and not all(_is_number(c, decimal) for c in second) \
                and all(_is_number(c, decimal) for c in split(lines[2])):
            unit_row = second
    body = "\n".join(lines[2 if unit_row else 1:])
    try:
        df = pd.read_csv(io.StringIO(body), sep=sep, header=None, names=cols, decimal=decimal,
                         engine="c" if sep != r"\s+" else "python", skipinitialspace=True)
    except (ValueError, pd.errors.ParserError) as exc:
        raise InputError(f"cannot be parsed as CSV ({exc})", source=str(path)) from None
    from .units import split_name_unit

    names: list[str] = []
    units: dict[str, str] = {}
    arrays: dict[str, np.ndarray] = {}
    for i, col in enumerate(cols):
        base, unit = split_name_unit(col)
        # Keep the full header as the channel name only if stripping the unit would clash.
        name = base if base not in arrays and base not in cols[:i] else col
        if unit_row and unit_row[i]:
            unit = unit_row[i]
        if unit:
            units[name] = unit
        names.append(name)
        arrays[name] = _numeric(df[col], name, path)
    notes = []
    if unit_row:
        notes.append("units from the second header row")
    return RawData(str(path), "csv", names, units, arrays.__getitem__, notes=notes)


def _numeric(series, name: str, path: Path) -> np.ndarray:
    import pandas as pd

    if series.dtype.kind in "fiub":
        return series.to_numpy(dtype=np.float64, na_value=np.nan)
    conv = pd.to_numeric(series, errors="coerce")
    bad = conv.isna() & series.notna() & (series.astype(str).str.strip() != "")
    if bad.all() and len(series) > 0:
        # A text column (a comment, a gear name): selectable, but fails if chosen.
        return np.full(len(series), np.nan)
    return conv.to_numpy(dtype=np.float64, na_value=np.nan)


# -- Parquet --------------------------------------------------------------------

def _read_parquet(path: Path) -> RawData:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    schema = table.schema
    units: dict[str, str] = {}
    meta = schema.metadata or {}
    if b"rollid.units" in meta:
        try:
            units.update({k: v for k, v in json.loads(meta[b"rollid.units"]).items() if v})
        except ValueError:
            pass
    from .units import split_name_unit

    names = []
    arrays: dict[str, np.ndarray] = {}
    for fld, col in zip(schema, table.columns, strict=True):
        fmeta = fld.metadata or {}
        unit = (fmeta.get(b"unit") or fmeta.get(b"units") or b"").decode() or None
        base, name_unit = split_name_unit(fld.name)
        name = fld.name if name_unit is None else base
        unit = unit or units.get(fld.name) or name_unit
        if unit:
            units[name] = unit
        names.append(name)
        if fld.type.id in _ARROW_TIME_IDS:
            arrays[name] = _arrow_time_seconds(col)
            units[name] = "s"
        else:
            try:
                arrays[name] = col.to_numpy(zero_copy_only=False).astype(np.float64)
            except (TypeError, ValueError):
                arrays[name] = np.full(len(col), np.nan)
    return RawData(str(path), "parquet", names, units, arrays.__getitem__)


def _arrow_ids() -> set[int]:
    import pyarrow as pa

    return {pa.timestamp("ns").id, pa.duration("ns").id}


try:
    _ARROW_TIME_IDS = _arrow_ids()
except ImportError:  # pragma: no cover
    _ARROW_TIME_IDS = set()


def _arrow_time_seconds(col) -> np.ndarray:
    # Timestamps and durations become seconds (since the epoch / as a span).
    arr = col.to_numpy(zero_copy_only=False)
    return arr.astype("datetime64[ns]" if arr.dtype.kind == "M" else "timedelta64[ns]") \
        .astype(np.int64).astype(np.float64) * 1e-9


# -- MDF (ASAM MDF 3 and 4) -------------------------------------------------------

def _read_mdf(path: Path) -> RawData:
    from asammdf import MDF

    try:
        mdf = MDF(str(path))
    except Exception as exc:  # asammdf raises many kinds on a broken file
        raise InputError(f"cannot be read as MDF ({type(exc).__name__}: {exc})",
                         source=str(path)) from None
    names: list[str] = []
    where: dict[str, tuple[int, int]] = {}
    dup: list[str] = []
    for gi, group in enumerate(mdf.groups):
        master = mdf.masters_db.get(gi)
        for ci, ch in enumerate(group.channels):
            if ci == master:
                continue
            if ch.name in where:
                dup.append(ch.name)
                continue
            where[ch.name] = (gi, ci)
            names.append(ch.name)
    cache: dict[str, tuple[np.ndarray, np.ndarray, str]] = {}

    def signal(name: str) -> tuple[np.ndarray, np.ndarray, str]:
        if name not in cache:
            gi, ci = where[name]
            sig = mdf.get(name, group=gi, index=ci)
            samples = np.asarray(sig.samples)
            if samples.dtype.kind not in "fiub":
                samples = np.full(samples.shape[0], np.nan)
            cache[name] = (np.asarray(sig.timestamps, dtype=np.float64),
                           samples.astype(np.float64).reshape(samples.shape[0], -1)[:, 0],
                           str(sig.unit or ""))
        return cache[name]

    units = {}
    for name in names:
        gi, ci = where[name]
        ch = mdf.groups[gi].channels[ci]
        unit = getattr(ch, "unit", "") or ""
        conv = getattr(ch, "conversion", None)
        if not unit and conv is not None:
            unit = getattr(conv, "unit", "") or ""
        if unit:
            units[name] = unit
    notes = [f"MDF version {mdf.version}, {len(mdf.groups)} channel group(s); each channel "
             "on its group's master time"]
    if dup:
        notes.append(f"channel name(s) in several groups, first one used: "
                     f"{', '.join(sorted(set(dup))[:5])}")
    return RawData(str(path), "mdf", names, units, lambda n: signal(n)[1],
                   time_of=lambda n: signal(n)[0], notes=notes)


# -- CarMaker ERG -------------------------------------------------------------------

_ERG_TYPES = {
    "float": "f4", "double": "f8", "longlong": "i8", "ulonglong": "u8", "long": "i4",
    "ulong": "u4", "int": "i4", "uint": "u4", "short": "i2", "ushort": "u2", "char": "i1",
    "uchar": "u1",
}
#: Bytes before the first record in an .erg file.
ERG_HEADER_SIZE = 16


def parse_infofile(text: str) -> dict[str, str]:
    """Parse a CarMaker info file: ``Key = value`` lines and ``Key:`` blocks of
    tab-indented continuation lines.  Comments start with ``#``."""
    out: dict[str, str] = {}
    key = None
    block: list[str] = []
    for line in text.splitlines():
        if key is not None:
            if line.startswith("\t"):
                block.append(line[1:])
                continue
            out[key] = "\n".join(block)
            key, block = None, []
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if "=" in stripped:
            k, v = stripped.split("=", 1)
            out[k.strip()] = v.strip()
        elif stripped.endswith(":"):
            key = stripped[:-1].strip()
    if key is not None:
        out[key] = "\n".join(block)
    return out


def _read_erg(path: Path) -> RawData:
    info_path = path.with_name(path.name + ".info")
    if not info_path.exists():
        raise InputError(f"the ERG info file {info_path.name} is missing beside it",
                         source=str(path))
    info = parse_infofile(info_path.read_text(encoding="utf-8", errors="replace"))
    fmt = info.get("File.Format", "erg").lower()
    if fmt not in ("erg", "erg2"):
        raise InputError(f"File.Format is '{fmt}', not erg", source=str(info_path))
    order = info.get("File.ByteOrder", "LittleEndian").lower()
    bo = ">" if order.startswith("big") else "<"
    fields: list[tuple[str, str]] = []
    i = 1
    while f"File.At.{i}.Name" in info:
        name = info[f"File.At.{i}.Name"]
        typ = info.get(f"File.At.{i}.Type", "")
        t = typ.strip().lower()
        if t in _ERG_TYPES:
            dt = bo + _ERG_TYPES[t]
        else:
            m = re.fullmatch(r"(\d+)\s*bytes?", t)
            if not m:
                raise InputError(f"File.At.{i}.Type '{typ}' is not a known ERG type",
                                 source=str(info_path), channel=name)
            dt = f"V{int(m.group(1))}"   # padding / raw bytes: skipped
        fields.append((name, dt))
        i += 1
    if not fields:
        raise InputError("no File.At.N.Name entries: no channels", source=str(info_path))
    dtype = np.dtype([(f"f{j}", d) for j, (_, d) in enumerate(fields)])
    raw = path.read_bytes()
    payload = len(raw) - ERG_HEADER_SIZE
    if payload < 0:
        raise InputError("shorter than the ERG header", source=str(path))
    nrec, rest = divmod(payload, dtype.itemsize)
    notes = []
    if rest:
        notes.append(f"last {rest} byte(s) are an incomplete record (file still being written?); "
                     "ignored")
    data = np.frombuffer(raw, dtype=dtype, count=nrec, offset=ERG_HEADER_SIZE)
    names, units, arrays = [], {}, {}
    for j, (name, dt) in enumerate(fields):
        if dt.startswith("V"):
            continue
        x = data[f"f{j}"].astype(np.float64)
        factor = _float(info.get(f"Quantity.{name}.Factor"), 1.0)
        offset = _float(info.get(f"Quantity.{name}.Offset"), 0.0)
        if factor != 1.0 or offset != 0.0:
            x = x * factor + offset
        arrays[name] = x
        names.append(name)
        unit = info.get(f"Quantity.{name}.Unit", "")
        if unit:
            units[name] = unit
    return RawData(str(path), "erg", names, units, arrays.__getitem__, notes=notes)


def _float(text: str | None, default: float) -> float:
    if text is None:
        return default
    try:
        val = float(text)
    except ValueError:
        return default
    return val if math.isfinite(val) else default


# -- MATLAB .mat (v4/v5 via scipy, v7.3 via h5py) --------------------------------------

def _read_mat(path: Path) -> RawData:
    with path.open("rb") as fh:
        head = fh.read(128)
    flat: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    if head[:4] == b"\x89HDF" or b"MATLAB 7.3" in head[:116] and _is_hdf5(path):
        _mat73(path, flat, units)
        version = "7.3 (HDF5)"
    else:
        import scipy.io

        try:
            mat = scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False,
                                   simplify_cells=True)
        except (ValueError, NotImplementedError, TypeError) as exc:
            raise InputError(f"cannot be read as MAT ({exc})", source=str(path)) from None
        for key, val in mat.items():
            if not key.startswith("__"):
                _flatten(key, val, flat, units)
        version = "5"
    if not flat:
        raise InputError("no numeric vectors in the MAT file", source=str(path))
    lengths = {k: v.size for k, v in flat.items()}
    names = list(flat)
    # For each channel, the time vectors of its length (in its own struct first).
    cand: dict[str, list[str]] = {}
    timeish = [n for n in names if _looks_like_time_name(n)]
    for n in names:
        same = [tn for tn in timeish if lengths[tn] == lengths[n] and tn != n]
        prefix = n.rsplit(".", 1)[0] if "." in n else ""
        same.sort(key=lambda tn: (not tn.startswith(prefix + ".") if prefix else False,
                                  tn.count(".")))
        cand[n] = same
    return RawData(str(path), "mat", names, units, flat.__getitem__, time_candidates=cand,
                   lengths=lengths, notes=[f"MATLAB v{version}"])


def _is_hdf5(path: Path) -> bool:
    with path.open("rb") as fh:
        fh.seek(512)
        return fh.read(4) == b"\x89HDF"


def _looks_like_time_name(name: str) -> bool:
    leaf = name.rsplit(".", 1)[-1].lower()
    return leaf in ("t", "time", "times", "timestamp", "timestamps", "zeit") or \
        "time" in leaf or leaf.startswith("t_")


def _flatten(prefix: str, val, flat: dict[str, np.ndarray], units: dict[str, str]) -> None:
    """Numeric vectors of a loaded MAT variable as dotted names; N×k matrices as
    ``name[i]`` columns; a ``units`` struct of strings gives units of its siblings."""
    if isinstance(val, dict):
        unit_map = None
        for k, v in val.items():
            if k.lower() in ("units", "unit") and isinstance(v, dict):
                unit_map = v
                continue
            _flatten(f"{prefix}.{k}", v, flat, units)
        if unit_map:
            for k, u in unit_map.items():
                if isinstance(u, str) and f"{prefix}.{k}" in flat:
                    units[f"{prefix}.{k}"] = u
        return
    arr = np.asarray(val)
    if arr.dtype.kind not in "fiub" or arr.size < 2:
        return
    if arr.ndim == 1:
        flat[prefix] = arr.astype(np.float64)
    elif arr.ndim == 2 and min(arr.shape) == 1:
        flat[prefix] = arr.reshape(-1).astype(np.float64)
    elif arr.ndim == 2 and min(arr.shape) <= 16:
        cols = arr if arr.shape[0] >= arr.shape[1] else arr.T
        for i in range(cols.shape[1]):
            flat[f"{prefix}[{i}]"] = cols[:, i].astype(np.float64)


def _mat73(path: Path, flat: dict[str, np.ndarray], units: dict[str, str]) -> None:
    import h5py

    def visit(prefix: str, obj) -> None:
        if isinstance(obj, h5py.Group):
            unit_map = None
            for k in obj:
                if k.startswith("#"):
                    continue
                if k.lower() in ("units", "unit") and isinstance(obj[k], h5py.Group):
                    unit_map = obj[k]
                    continue
                visit(f"{prefix}.{k}" if prefix else k, obj[k])
            if unit_map is not None:
                for k in unit_map:
                    full = f"{prefix}.{k}" if prefix else k
                    u = _mat73_string(unit_map[k])
                    if u and full in flat:
                        units[full] = u
            return
        cls = obj.attrs.get("MATLAB_class", b"")
        cls = cls.decode() if isinstance(cls, bytes) else str(cls)
        if cls in ("char", "cell", "struct") or obj.dtype.kind not in "fiub":
            return
        # MATLAB stores arrays column-major, so h5py sees them transposed.
        _flatten(prefix, np.asarray(obj[()]).T, flat, units)

    with h5py.File(path, "r") as fh:
        visit("", fh)


def _mat73_string(ds) -> str | None:
    try:
        cls = ds.attrs.get("MATLAB_class", b"")
        if (cls.decode() if isinstance(cls, bytes) else cls) != "char":
            return None
        return "".join(chr(c) for c in np.asarray(ds[()]).reshape(-1))
    except (TypeError, ValueError, AttributeError):
        return None
