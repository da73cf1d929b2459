"""File formats: each reader turns a file into :class:`RawData`, nothing more.

:class:`RawData` is the raw file's view: channel names, the unit each channel
carries in the file (if any), a loader of the raw samples and, where the format
has one, each channel's own time base (MDF groups, multi-rate MAT files).
Choosing channels, units, resampling and checking happen later, in
:mod:`.reader`, the same way for every format.

Files are opened read-only and never modified.  The readers are written for
hostile files too (see ``docs/io.md``, "Safety"): only the channels asked for
are loaded (Parquet columns, MDF channels, CSV columns), decompressed data is
bounded (:data:`MAX_EXPANSION`, :data:`MIN_ALLOWANCE`), MATLAB v7.3 (HDF5) files
may not point outside themselves (external storage, external links, virtual
datasets) nor loop or nest deeper than :data:`MAX_HDF5_DEPTH`, and every failure
of a reader or the library behind it becomes one :class:`InputError` naming the
file (and the channel).
"""

from __future__ import annotations

import contextlib
import gzip
import io
import json
import math
import re
import shutil
import sys
import tempfile
import warnings
import zlib
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..record import InputError

__all__ = [
    "FORMATS", "MAX_EXPANSION", "MAX_HDF5_DEPTH", "MIN_ALLOWANCE", "RawData", "detect_format",
    "open_raw", "private_tempdir",
]

#: Decompressed data may be at most this many times the file's size (gzip text, HDF5
#: datasets, Parquet column chunks) ...
MAX_EXPANSION = 20
#: ... or this many bytes, whichever is larger.  Real measurement files compress 2-10x
#: (a constant channel more); a decompression bomb 1000x and more.
MIN_ALLOWANCE = 64 * 2**20
#: Deepest group nesting read in a MATLAB v7.3 (HDF5) file (MATLAB structs nest a few levels).
MAX_HDF5_DEPTH = 32
#: Most HDF5 objects (groups and datasets) visited in one file.
MAX_HDF5_OBJECTS = 100_000


def allowance(path: Path) -> int:
    """Most bytes of decompressed data read from ``path`` (see :data:`MAX_EXPANSION`)."""
    try:
        size = path.stat().st_size
    except OSError:
        size = 0
    return max(MIN_ALLOWANCE, MAX_EXPANSION * size)


@dataclass
class RawData:
    """The channels of one file, as stored.

    names : every channel, in file order.
    units : channel -> unit string found in the file (absent when the file has none).
    loader : channel -> raw samples (1-D float array, NaN for empty cells).
    fetch : load several channels at once (one pass over a CSV, one Parquet read, one MDF
        selection); the reader calls it with the channels it uses before ``values``.
    time_of : channel -> its own time stamps [s] where the format defines them
        (MDF masters); ``None`` for table formats, where a time column is chosen.
    masters : the names of the format's own time channels (MDF masters) -> what they are;
        they are not in ``names``, as every channel already comes on its master.
    time_candidates : for formats with per-channel lengths (MAT), channel -> the
        names of time vectors that have its length.
    notes, warnings : what the format reader did worth saying, and doubts.
    close : release the file (and any temporary folder); called by the reader.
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
    warnings: list[str] = field(default_factory=list)
    fetch: Callable[[list[str]], None] | None = None
    masters: dict[str, str] = field(default_factory=dict)
    close: Callable[[], None] = lambda: None
    #: bytes of float64 channels above which ``prefetch`` reads them out of core
    #: (:mod:`.ondisk`); ``None``: always into memory
    memory_budget: int | None = None

    def values(self, name: str) -> np.ndarray:
        with _as_input_error(self.source, self.format, name):
            return self.loader(name)

    def prefetch(self, names: Iterable[str]) -> None:
        """Load ``names`` in one go where the format can (a no-op where it loads eagerly)."""
        wanted = list(dict.fromkeys(n for n in names if n in self._known))
        if self.fetch is not None and wanted:
            with _as_input_error(self.source, self.format, None):
                self.fetch(wanted, self.memory_budget)

    @property
    def _known(self) -> set[str]:
        return set(self.names)

    def __enter__(self) -> RawData:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def _as_input_error(source: str, fmt: str, channel: str | None) -> Iterator[None]:
    """Whatever a reader or the library under it raises becomes one :class:`InputError`."""
    try:
        yield
    except InputError:
        raise
    except MemoryError:
        raise InputError(f"too large to read into memory as {fmt.upper()}", source=source,
                         channel=channel) from None
    except RecursionError:
        raise InputError(f"cannot be read as {fmt.upper()}: structure nested too deeply",
                         source=source, channel=channel) from None
    except Exception as exc:  # a corrupt file makes the libraries raise all kinds
        text = " ".join(str(exc).split())[:300]
        raise InputError(f"cannot be read as {fmt.upper()} ({type(exc).__name__}"
                         f"{': ' + text if text else ''})", source=source,
                         channel=channel) from None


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
    """Open ``path`` read-only as :class:`RawData` (format from the suffix).

    Call ``raw.close()`` (or use it as a context manager) when done: MDF files stay
    open until then, and their private temporary folder is removed there.
    """
    p = Path(path)
    if not p.exists():
        raise InputError("file not found", source=str(p))
    if p.is_dir():
        raise InputError("is a directory, not a measurement file", source=str(p))
    if not p.is_file():
        raise InputError("is not a regular file (a device, pipe or socket?)", source=str(p))
    with _as_input_error(str(p), "file", None):
        fmt = detect_format(p)
    reader = {"csv": _read_csv, "parquet": _read_parquet, "mdf": _read_mdf, "erg": _read_erg,
              "mat": _read_mat}[fmt]
    with _as_input_error(str(p), fmt, None):
        raw = reader(p)
    try:
        _apply_sidecar_units(p, raw)
    except Exception:
        raw.close()
        raise
    return raw


def _apply_sidecar_units(path: Path, raw: RawData) -> None:
    """Units from ``<file>.meta.json`` (written by :func:`rollid.io.write_table`)."""
    side = path.with_name(path.name + ".meta.json")
    if not side.is_file():
        return
    try:
        if side.stat().st_size > 16 * 2**20:
            raise ValueError("larger than 16 MB")
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        raw.notes.append(f"ignored unreadable sidecar {side.name}")
        return
    units = meta.get("units") if isinstance(meta, dict) else None
    if isinstance(units, dict):
        used = 0
        known = raw._known
        for name, unit in units.items():
            if name in known and name not in raw.units and isinstance(unit, str) and unit:
                raw.units[name] = unit
                used += 1
        if used:
            raw.notes.append(f"units of {used} channel(s) from {side.name}")


def _duplicates(names: list[str], source: str, what: str = "column") -> None:
    """Refuse repeated channel names, listing where each one is (a guess would be silent)."""
    counts = Counter(names)
    dup = [n for n, c in counts.items() if c > 1]
    if not dup:
        return
    where: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        if counts[n] > 1:
            where.setdefault(n, []).append(i + 1)
    listed = "; ".join(f"'{n}' ({what}s {', '.join(map(str, where[n][:6]))})" for n in dup[:5])
    more = f" and {len(dup) - 5} more" if len(dup) > 5 else ""
    raise InputError(f"duplicate channel names, which one is meant cannot be told: {listed}"
                     f"{more}; rename them in the file", source=source)


# -- text (CSV) ---------------------------------------------------------------------

class _Bounded(io.RawIOBase):
    """A binary stream that refuses to give more than ``limit`` bytes (decompression bombs)
    and turns gzip's failures into one :class:`InputError`."""

    def __init__(self, inner, limit: int, source: str) -> None:
        self._inner, self._limit, self._source, self._count = inner, limit, source, 0

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        try:
            data = self._inner.read(len(b))
        except EOFError:
            raise InputError("truncated gzip data: the file ends before the end of its "
                             "compressed stream (an interrupted copy or download?)",
                             source=self._source) from None
        except (zlib.error, gzip.BadGzipFile, OSError) as exc:
            raise InputError(f"corrupt gzip data ({exc})", source=self._source) from None
        self._count += len(data)
        if self._count > self._limit:
            raise InputError(f"decompresses to more than {self._limit / 2**20:.0f} MB "
                             f"({MAX_EXPANSION}x the file's size, at least "
                             f"{MIN_ALLOWANCE / 2**20:.0f} MB): refused as a decompression "
                             "bomb; decompress it yourself if it is genuine",
                             source=self._source)
        b[: len(data)] = data
        return len(data)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._inner.close()
        super().close()


def _binary(path: Path):
    """The file's bytes, decompressed (and bounded) for ``.gz``."""
    fh = path.open("rb")
    if not path.name.lower().endswith(".gz"):
        return fh
    return io.BufferedReader(_Bounded(gzip.GzipFile(fileobj=fh, mode="rb"), allowance(path),
                                      str(path)), buffer_size=1 << 20)


def _encoding(path: Path) -> str:
    with contextlib.closing(_binary(path)) as fh:
        head = fh.read(1 << 20)
    for enc in ("utf-8-sig", "cp1252"):
        try:
            head.decode(enc)
            return enc
        except UnicodeDecodeError as exc:
            if enc == "utf-8-sig" and exc.start >= len(head) - 3:
                return enc   # a character cut at the end of the sample
    return "latin-1"


def _text(path: Path, encoding: str) -> io.TextIOWrapper:
    # Characters that do not decode (a text column in another code page) become U+FFFD:
    # they can only be in text cells, which are not numbers either way.
    return io.TextIOWrapper(_binary(path), encoding=encoding, errors="replace", newline=None)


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


_COMMA_DECIMAL = re.compile(r"^\s*\"?[-+]?\d*,\d+([eE][-+]?\d+)?\"?\s*$")
_POINT_DECIMAL = re.compile(r"^\s*\"?[-+]?\d*\.\d+([eE][-+]?\d+)?\"?\s*$")
#: Data lines looked at to tell the decimal mark and a unit row.
_SNIFF_LINES = 200
#: Rows parsed at a time from a CSV file.
CSV_CHUNK = 1 << 18


@dataclass
class _CsvLayout:
    sep: str
    decimal: str
    cols: list[str]
    skip: int            # raw lines before the first data line
    unit_row: list[str] | None
    encoding: str


def _csv_layout(path: Path) -> _CsvLayout:
    enc = _encoding(path)
    head: str | None = None
    data: list[str] = []
    skip = 0
    with contextlib.closing(_text(path, enc)) as fh:
        for line in fh:
            if head is None:
                skip += 1
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            if head is None:
                head = line.rstrip("\r\n")
                continue
            data.append(line.rstrip("\r\n"))
            if len(data) >= _SNIFF_LINES:
                break
    if head is None:
        raise InputError("empty file (no header, no data)", source=str(path))
    # The separator is the most frequent candidate in the header line.
    sep = max([",", ";", "\t", "|"], key=head.count)
    if head.count(sep) == 0:
        sep = r"\s+"
    split = (lambda s: s.split()) if sep == r"\s+" else (lambda s: s.split(sep))
    # Locales that write decimal commas separate with ';' or tabs.  Decided on many cells
    # of many lines: a file whose last row holds integers only still has commas elsewhere.
    decimal = "."
    if sep != ",":
        cells = [c for ln in data for c in split(ln)]
        commas = sum(1 for c in cells if _COMMA_DECIMAL.match(c))
        points = sum(1 for c in cells if _POINT_DECIMAL.match(c))
        if commas > points:
            decimal = ","
    cols = [c.strip().strip('"') for c in split(head)]
    _duplicates(cols, str(path))
    # A second header row of units ("s", "m/s^2", ...) is a common DAQ export.
    unit_row: list[str] | None = None
    if len(data) > 1:
        second = [c.strip().strip('"') for c in split(data[0])]
        if len(second) == len(cols) and not all(_is_number(c, decimal) for c in second) \
                and all(_is_number(c, decimal) for c in split(data[1])):
            unit_row = second
    return _CsvLayout(sep, decimal, cols, skip, unit_row, enc)


def _read_csv(path: Path) -> RawData:
    from .units import split_name_unit

    lay = _csv_layout(path)
    names: list[str] = []
    units: dict[str, str] = {}
    column_of: dict[str, int] = {}
    seen: set[str] = set(lay.cols)
    for i, col in enumerate(lay.cols):
        base, unit = split_name_unit(col)
        # Keep the full header as the channel name if stripping the unit would clash.
        name = col if (base != col and base in seen) or base in column_of else base
        seen.add(name)
        if lay.unit_row and lay.unit_row[i]:
            unit = lay.unit_row[i]
        if unit:
            units[name] = unit
        names.append(name)
        column_of[name] = i
    cache: dict[str, np.ndarray] = {}

    def fetch(wanted: list[str], budget: int | None = None) -> None:
        todo = [n for n in wanted if n not in cache]
        if todo:
            cache.update(_csv_columns(path, lay, {n: column_of[n] for n in todo}, budget))

    def load(name: str) -> np.ndarray:
        fetch([name])
        return cache[name]

    notes = ["units from the second header row"] if lay.unit_row else []
    if lay.decimal == ",":
        notes.append("decimal commas")
    return RawData(str(path), "csv", names, units, load, fetch=fetch, notes=notes,
                   close=cache.clear)


def _csv_columns(path: Path, lay: _CsvLayout, which: dict[str, int], budget: int | None = None,
                 chunk: int | None = None) -> dict[str, np.ndarray]:
    """Parse only the columns ``which`` (name -> position), streaming the file in chunks of
    ``chunk`` rows; the columns go out of core (:mod:`.ondisk`) once they pass
    ``budget`` bytes together."""
    import pandas as pd

    from .ondisk import ColumnSink

    order = sorted(set(which.values()))
    chunk = chunk or CSV_CHUNK
    limit = None if budget is None else budget // max(len(which), 1)
    sinks = {name: ColumnSink(False, spill=limit) for name in which}
    with contextlib.closing(_text(path, lay.encoding)) as fh:
        for _ in range(lay.skip):
            fh.readline()
        while lay.unit_row:   # the unit row: the next line that is not blank or a comment
            line = fh.readline()
            if not line or (line.strip() and not line.lstrip().startswith("#")):
                break
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")   # mixed-type chunks: text cells, said later
                reader = pd.read_csv(fh, sep=lay.sep, header=None,
                                     names=list(range(len(lay.cols))), usecols=order,
                                     decimal=lay.decimal, engine="c", comment="#",
                                     skipinitialspace=True, skip_blank_lines=True,
                                     index_col=False, on_bad_lines="error", chunksize=chunk)
                with reader:
                    for df in reader:
                        for name, i in which.items():
                            sinks[name].append(_numeric(df[i]))
                        del df
        except InputError:
            raise
        except pd.errors.EmptyDataError:
            pass
        except (ValueError, pd.errors.ParserError) as exc:
            text = " ".join(str(exc).split())[:200]
            raise InputError(f"cannot be parsed as CSV ({text})", source=str(path)) from None
    return {name: sink.finish() for name, sink in sinks.items()}


def _numeric(series) -> np.ndarray:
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

#: Rows read at a time from a Parquet file (within its row groups).
PARQUET_BATCH = 1 << 18

def _read_parquet(path: Path) -> RawData:
    import pyarrow.parquet as pq

    from .units import split_name_unit

    pf = pq.ParquetFile(path)
    src = str(path)
    meta = pf.metadata
    # Column chunks are compressed: the sizes they expand to are in the footer.
    full = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
    if full > allowance(path):
        raise InputError(f"its columns expand to {full / 2**20:.0f} MB, more than "
                         f"{MAX_EXPANSION}x the file's size: refused as a decompression bomb",
                         source=src)
    schema = pf.schema_arrow
    units: dict[str, str] = {}
    notes: list[str] = []
    warnings_: list[str] = []
    smeta = schema.metadata or {}
    if b"rollid.units" in smeta:
        try:
            given = json.loads(smeta[b"rollid.units"])
        except (ValueError, RecursionError):
            given = None
        if isinstance(given, dict):
            odd = [k for k, v in given.items() if not isinstance(v, str | type(None))]
            units.update({str(k): v for k, v in given.items() if isinstance(v, str) and v})
            if odd:
                warnings_.append(f"schema metadata rollid.units: ignored non-text unit(s) of "
                                 f"{', '.join(repr(k) for k in odd[:5])}")
        else:
            warnings_.append("schema metadata rollid.units is not a JSON object of "
                             "channel: unit; ignored")
    names: list[str] = []
    field_of: dict[str, str] = {}
    time_fields: set[str] = set()
    for fld in schema:
        fmeta = fld.metadata or {}
        raw_unit = fmeta.get(b"unit") or fmeta.get(b"units") or b""
        unit = raw_unit.decode("utf-8", errors="replace").strip() or None
        base, name_unit = split_name_unit(fld.name)
        name = fld.name if name_unit is None else base
        if name in field_of:
            name = fld.name
        unit = unit or units.get(fld.name) or name_unit
        if unit:
            units[name] = unit
        names.append(name)
        field_of[name] = fld.name
        if fld.type.id in _ARROW_TIME_IDS:
            time_fields.add(name)
            units[name] = "s"
    _duplicates([field_of[n] for n in names], src)
    cache: dict[str, np.ndarray] = {}

    def fetch(wanted: list[str], budget: int | None = None) -> None:
        todo = [n for n in wanted if n not in cache]
        if not todo:
            return
        # Only the columns used are read, a row group (or batch) at a time, into one
        # float64 array per channel: a wide or long file costs what its few channels cost,
        # once; beyond ``budget`` bytes the arrays are mapped temporary files (.ondisk).
        import pyarrow as pa

        from .ondisk import ColumnSink

        nrows = meta.num_rows
        disk = budget is not None and 8 * nrows * len(todo) > budget
        sinks = {n: ColumnSink(disk, size=nrows) for n in todo}
        buf = np.empty(0)
        columns = [field_of[n] for n in todo]
        # By row groups; out of core by batches if a row group is large (a file may hold
        # one huge one): batches cost more (their reads run ahead: +70 MB at 1 h).
        big = max((meta.row_group(i).num_rows for i in range(meta.num_row_groups)), default=0)
        parts = (pf.iter_batches(batch_size=PARQUET_BATCH, columns=columns, use_threads=False)
                 if disk and big > PARQUET_BATCH else
                 (pf.read_row_group(i, columns=columns, use_threads=False)
                  for i in range(meta.num_row_groups)))
        for part in parts:
            k = part.num_rows
            if buf.size < k:
                buf = np.empty(k)
            for n, arr in zip(todo, part.columns, strict=True):
                col = pa.chunked_array([arr]) if isinstance(arr, pa.Array) else arr
                vals = None if n in time_fields else _float64_values(col)
                if vals is not None:   # written (or copied) straight from Arrow's buffer
                    sinks[n].append(vals)
                    continue
                if not (n not in time_fields and _fill_float64(col, buf[:k])):
                    buf[:k] = _arrow_column(col, n in time_fields)
                sinks[n].append(buf[:k])
            del part
        del buf, parts
        with contextlib.suppress(Exception):
            pa.default_memory_pool().release_unused()   # give the chunks back to the OS
        cache.update({n: sink.finish() for n, sink in sinks.items()})

    def load(name: str) -> np.ndarray:
        fetch([name])
        return cache[name]

    def close() -> None:
        cache.clear()
        with contextlib.suppress(Exception):
            pf.close()

    return RawData(src, "parquet", names, units, load, fetch=fetch, notes=notes,
                   warnings=warnings_, close=close)


def _float64_values(col) -> np.ndarray | None:
    """The values of a float64 column of one chunk without nulls, as a read-only view of
    Arrow's buffer (no copy); ``None`` for any other column."""
    import pyarrow as pa

    if not pa.types.is_float64(col.type) or col.num_chunks != 1 or col.null_count:
        return None
    chunk = col.chunk(0)
    return np.frombuffer(chunk.buffers()[1], dtype=np.float64, count=len(chunk),
                         offset=8 * chunk.offset)


def _fill_float64(col, out: np.ndarray) -> bool:
    """Copy a numeric Arrow column into ``out`` (nulls as NaN) straight from its buffers;
    False for a type this does not handle (then :func:`_arrow_column`).  Arrow's own
    ``to_numpy`` imports pandas (40 MB resident) even for a plain float column."""
    import pyarrow as pa

    typ = col.type
    if not (pa.types.is_integer(typ) or pa.types.is_floating(typ)):
        return False
    try:
        if not pa.types.is_float64(typ):
            col = col.cast(pa.float64(), safe=False)
        at = 0
        for chunk in col.chunks:
            k = len(chunk)
            bufs = chunk.buffers()
            vals = np.frombuffer(bufs[1], dtype=np.float64, count=k, offset=8 * chunk.offset)
            dst = out[at:at + k]
            dst[:] = vals
            if chunk.null_count:
                bits = np.unpackbits(np.frombuffer(bufs[0], dtype=np.uint8),
                                     bitorder="little")[chunk.offset:chunk.offset + k]
                dst[bits == 0] = np.nan
            at += k
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, TypeError, ValueError):
        return False
    return at == out.size


def _arrow_column(col, is_time: bool) -> np.ndarray:
    import pyarrow as pa

    if is_time:
        return _arrow_time_seconds(col)
    typ = col.type
    if not (pa.types.is_integer(typ) or pa.types.is_floating(typ) or pa.types.is_boolean(typ)
            or pa.types.is_decimal(typ) or pa.types.is_dictionary(typ)):
        return np.full(len(col), np.nan)   # text, lists, structs: not a signal
    try:
        if pa.types.is_dictionary(typ):
            col = col.cast(typ.value_type)
        if not pa.types.is_float64(col.type):
            col = col.cast(pa.float64(), safe=False)
        # One float64 copy; nulls become NaN.
        return col.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, TypeError, ValueError):
        return np.full(len(col), np.nan)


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

@contextlib.contextmanager
def private_tempdir(prefix: str = "rollid-") -> Iterator[Path]:
    """A temporary folder only this user can read, removed on leaving (also on errors and
    on the exceptions signals are turned into).  asammdf copies "unfinalised" MDF files
    there instead of into the shared temporary folder."""
    path = Path(tempfile.mkdtemp(prefix=prefix))   # mode 0700
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _asammdf_stdout():
    """asammdf (8.8) prints to stdout: a timing line when one of its read loops takes over
    10 s, and tracebacks it swallows.  rollid's stdout may be a results stream
    (``--json -``), so while asammdf works its prints go to stderr."""
    return contextlib.redirect_stdout(sys.stderr)


class _QuietUnraisable:
    """asammdf's ``MDF4.__del__`` fails on its own error path (it deletes ``self._file``
    before ``close`` reads it) and Python prints that as "Exception ignored in ...".  Those
    from asammdf are swallowed while a file is opened and collected; others pass."""

    def __enter__(self):
        self._old = sys.unraisablehook

        def hook(u):
            obj = getattr(u, "object", None)
            mods = (getattr(obj, "__module__", None), getattr(type(obj), "__module__", None))
            if any("asammdf" in (m or "") for m in mods):
                return
            self._old(u)

        sys.unraisablehook = hook
        return self

    def __exit__(self, *exc):
        import gc

        gc.collect()
        sys.unraisablehook = self._old


def _read_mdf(path: Path) -> RawData:
    import asammdf
    from asammdf import MDF

    src = str(path)
    stack = contextlib.ExitStack()
    tmp = stack.enter_context(private_tempdir("rollid-mdf-"))
    try:
        failed = None
        with _QuietUnraisable(), _asammdf_stdout():
            try:
                stream = _mdf_stream(path)
                if stream is not None:
                    stack.callback(stream.close)
                mdf = MDF(stream if stream is not None else str(path),
                          temporary_folder=str(tmp), process_bus_logging=False)
            except Exception as exc:  # asammdf raises many kinds on a broken file
                failed = f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
            # Leaving the except clause drops the traceback, and with it asammdf's half-made
            # object, whose __del__ fails: that happens here, under the quiet hook.
        if failed is not None:
            raise InputError(f"cannot be read as MDF ({failed})", source=src)
        stack.callback(mdf.close)
        with contextlib.suppress(Exception):   # fragments of a group's records: 16 MiB
            mdf.configure(read_fragment_size=MDF_FRAGMENT)
        names: list[str] = []
        where: dict[str, tuple[int, int]] = {}
        masters: dict[str, str] = {}
        dup: list[str] = []
        for gi, group in enumerate(mdf.groups):
            master = mdf.masters_db.get(gi)
            for ci, ch in enumerate(group.channels):
                if ci == master:
                    masters.setdefault(ch.name, f"master of channel group {gi}")
                    continue
                if ch.name in where:
                    dup.append(ch.name)
                    continue
                where[ch.name] = (gi, ci)
                names.append(ch.name)
        units: dict[str, str] = {}
        for name in names:
            gi, ci = where[name]
            ch = mdf.groups[gi].channels[ci]
            unit = getattr(ch, "unit", "") or ""
            conv = getattr(ch, "conversion", None)
            if not unit and conv is not None:
                unit = getattr(conv, "unit", "") or ""
            if unit:
                units[name] = str(unit)
    except BaseException:
        stack.close()
        raise
    cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def fetch(wanted: list[str], budget: int | None = None) -> None:
        with _asammdf_stdout():
            _fetch(wanted, budget)

    def _fetch(wanted: list[str], budget: int | None = None) -> None:
        todo = [n for n in wanted if n not in cache]
        if not todo:
            return
        for n in todo:
            _check_conversion(mdf, *where[n], n, src)
        records = {gi: int(mdf.groups[gi].channel_group.cycles_nr)
                   for gi in {where[n][0] for n in todo}}
        if budget is not None and \
                8 * (sum(records[where[n][0]] for n in todo) + sum(records.values())) > budget:
            _mdf_ranges(mdf, {n: where[n] for n in todo}, records, cache, src)
            return
        try:
            sigs = mdf.select([(n, *where[n]) for n in todo])
        except Exception as exc:
            text = " ".join(str(exc).split())[:300]
            raise InputError(f"cannot read MDF channel(s) {', '.join(todo)} "
                             f"({type(exc).__name__}: {text})", source=src) from None
        for n, sig in zip(todo, sigs, strict=True):
            samples = np.asarray(sig.samples)
            if samples.size == 0 or samples.shape[0] == 0:
                raise InputError("the MDF channel has no samples", source=src, channel=n)
            if samples.dtype.kind not in "fiub" or samples.ndim > 2 or \
                    (samples.ndim == 2 and samples.shape[1] != 1):
                raise InputError(f"the MDF channel is not a scalar number per sample "
                                 f"(samples of type {samples.dtype}, shape {samples.shape})",
                                 source=src, channel=n)
            ts = np.asarray(sig.timestamps, dtype=np.float64)
            if ts.shape[0] != samples.shape[0]:
                raise InputError(f"the MDF channel has {samples.shape[0]} samples but its "
                                 f"master {ts.shape[0]} time stamps", source=src, channel=n)
            # Channels of one group share one master: keep one copy of it, not one each.
            for other, _ in cache.values():
                if other.shape == ts.shape and np.array_equal(other, ts):
                    ts = other
                    break
            cache[n] = (_owned(ts), _owned(samples))
            del sig
        del sigs

    def signal(name: str) -> tuple[np.ndarray, np.ndarray]:
        fetch([name])
        return cache[name]

    def close() -> None:
        cache.clear()
        with _QuietUnraisable():
            stack.close()

    notes = [f"MDF version {mdf.version}, {len(mdf.groups)} channel group(s); each channel "
             f"on its group's master time (asammdf {asammdf.__version__})"]
    if dup:
        notes.append(f"channel name(s) in several groups, first one used: "
                     f"{', '.join(sorted(set(dup))[:5])}")
    return RawData(src, "mdf", names, units, lambda n: signal(n)[1],
                   time_of=lambda n: signal(n)[0], fetch=fetch, masters=masters, notes=notes,
                   close=close)


#: Bytes of a channel group's records asammdf reads at a time (its default: 256 MiB).
MDF_FRAGMENT = 16 * 2**20


def _mdf_stream(path: Path):
    """A finalised MDF4 file as an open binary file, else ``None`` (asammdf opens the path).

    Given a path, asammdf maps the whole file into memory and reads it through the map:
    every page it has read stays resident while the file is open (a 10 h file at 1 kHz:
    2.7 GB, and 1 h read peaked at 677 MB).  Given a file object it reads with ``read``
    (through the page cache, not the process's memory).  An unfinalised file
    (``UnFinMF`` or unfinalised flags in the identification block) is left to asammdf's
    own path, which copies it into the private temporary folder to finalise it."""
    with path.open("rb") as fh:
        ident = fh.read(64)
    if len(ident) < 64 or not ident.startswith(b"MDF     ") or ident[8:9] < b"4":
        return None
    if int.from_bytes(ident[60:62], "little") or int.from_bytes(ident[62:64], "little"):
        return None
    return path.open("rb")


#: Records read at a time from an MDF channel group out of core.
MDF_RECORDS = 1 << 20


def _mdf_ranges(mdf, where: dict[str, tuple[int, int]], records: dict[int, int],
                cache: dict[str, tuple[np.ndarray, np.ndarray]], src: str,
                step: int | None = None) -> None:
    """Read channels ``where`` (name -> (group, index)) by ranges of ``step`` records into
    mapped temporary files (:mod:`.ondisk`): asammdf's ``select`` loads a group's records
    whole (a 10 h group of 5 float64 and 5 float32 channels at 1 kHz: 2.4 GB).  A group's
    master is kept once for its channels."""
    from .ondisk import ColumnSink

    step = step or MDF_RECORDS
    for gi, count in records.items():
        names = [n for n, (g, _) in where.items() if g == gi]
        sinks = {n: ColumnSink(True) for n in names}
        master = ColumnSink(True)
        for at in range(0, max(count, 1), step):
            for j, n in enumerate(names):
                try:   # (samples_only with a record range fails in asammdf 8.8)
                    got = mdf.get(group=gi, index=where[n][1], record_offset=at,
                                  record_count=min(step, count - at))
                except Exception as exc:
                    text = " ".join(str(exc).split())[:300]
                    raise InputError(f"cannot read MDF channel ({type(exc).__name__}: "
                                     f"{text})", source=src, channel=n) from None
                if j == 0:
                    master.append(np.asarray(got.timestamps, dtype=np.float64))
                sinks[n].append(_mdf_samples(got.samples, n, src))
                del got
        ts = master.finish()
        for n in names:
            x = sinks[n].finish()
            if x.size == 0:
                raise InputError("the MDF channel has no samples", source=src, channel=n)
            if x.size != ts.size:
                raise InputError(f"the MDF channel has {x.size} samples but its master "
                                 f"{ts.size} time stamps", source=src, channel=n)
            cache[n] = (ts, x)


def _mdf_samples(samples, n: str, src: str) -> np.ndarray:
    samples = np.asarray(samples)
    if samples.dtype.kind not in "fiub" or samples.ndim > 2 or \
            (samples.ndim == 2 and samples.shape[1] != 1):
        raise InputError(f"the MDF channel is not a scalar number per sample "
                         f"(samples of type {samples.dtype}, shape {samples.shape})",
                         source=src, channel=n)
    return samples.reshape(-1)


def _owned(a: np.ndarray) -> np.ndarray:
    """``a`` as a 1-D float64 array owning its data (a view would keep its base alive
    and be copied again by the Record)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 1:
        a = a.reshape(-1)
    return a if a.flags.owndata else a.copy()


def _check_conversion(mdf, gi: int, ci: int, name: str, src: str) -> None:
    """An algebraic conversion that cannot be evaluated must not give raw values silently.

    asammdf evaluates the formula with numexpr and falls back to sympy; without sympy, or
    for some formulas, it returns the raw values unchanged.  The formula is tried on a few
    values here: an error is refused, raw values back from a formula that is not the
    identity are refused too."""
    conv = getattr(mdf.groups[gi].channels[ci], "conversion", None)
    if conv is None:
        return
    ctype = getattr(conv, "conversion_type", None)
    v3 = "v2_v3" in type(conv).__module__
    if ctype != (10 if v3 else 3):        # algebraic: 3 in MDF4, 10 ("formula") in MDF3
        return
    formula = getattr(conv, "formula", None)
    if isinstance(formula, bytes):
        formula = formula.decode("latin-1", errors="replace")
    formula = str(formula or "").strip("\0 ")
    probe = np.array([0.5, 1.5, 2.5, 3.5])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = np.asarray(conv.convert(probe.copy()), dtype=np.float64)
    except Exception as exc:
        raise InputError(f"its conversion formula '{formula}' cannot be evaluated "
                         f"({type(exc).__name__}); refusing rather than reading raw values",
                         source=src, channel=name) from None
    try:   # what the formula gives, evaluated as asammdf's first choice does
        import numexpr

        ref = np.asarray(numexpr.evaluate(formula.replace("X1", "X"),
                                          local_dict={"X": probe.copy()}), dtype=np.float64)
    except Exception:
        ref = None
    if ref is not None and ref.shape == probe.shape and np.allclose(out, ref):
        return
    if out.shape != probe.shape or np.array_equal(out, probe):
        raise InputError(f"its conversion formula '{formula}' was not applied (the library "
                         "returned raw values); refusing rather than reading raw values",
                         source=src, channel=name)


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
    if info_path.stat().st_size > 64 * 2**20:
        raise InputError("the ERG info file is larger than 64 MB; not an info file",
                         source=str(info_path))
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
    _duplicates([n for n, d in fields if not d.startswith("V")], str(info_path),
                what="File.At entry")
    dtype = np.dtype([(f"f{j}", d) for j, (_, d) in enumerate(fields)])
    payload = path.stat().st_size - ERG_HEADER_SIZE
    if payload < 0:
        raise InputError("shorter than the ERG header", source=str(path))
    nrec, rest = divmod(payload, dtype.itemsize)
    notes = []
    if rest:
        notes.append(f"last {rest} byte(s) are an incomplete record (file still being written?); "
                     "ignored")
    # Mapped read-only: only the channels used are copied out of the file.
    data = np.memmap(path, dtype=dtype, mode="r", offset=ERG_HEADER_SIZE, shape=(nrec,)) \
        if nrec else np.zeros(0, dtype=dtype)
    names, units = [], {}
    column_of: dict[str, int] = {}
    for j, (name, dt) in enumerate(fields):
        if dt.startswith("V"):
            continue
        column_of[name] = j
        names.append(name)
        unit = info.get(f"Quantity.{name}.Unit", "")
        if unit:
            units[name] = unit

    def load(name: str) -> np.ndarray:
        x = np.array(data[f"f{column_of[name]}"], dtype=np.float64)
        factor = _float(info.get(f"Quantity.{name}.Factor"), 1.0)
        offset = _float(info.get(f"Quantity.{name}.Offset"), 0.0)
        if factor != 1.0 or offset != 0.0:
            x = x * factor + offset
        return x

    def close() -> None:
        mm = getattr(data, "_mmap", None)
        if mm is not None:
            with contextlib.suppress(Exception):
                mm.close()

    return RawData(str(path), "erg", names, units, load, notes=notes, close=close)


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
    size = path.stat().st_size
    if size < 128:
        raise InputError(f"too short for a MATLAB file ({size} byte(s); the header alone is "
                         "128)", source=str(path))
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
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                mat = scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False,
                                       simplify_cells=True)
        except Exception as exc:
            text = " ".join(str(exc).split())[:200]
            raise InputError(f"cannot be read as MAT ({type(exc).__name__}: {text})",
                             source=str(path)) from None
        budget = [allowance(path)]
        for key, val in mat.items():
            if not key.startswith("__"):
                _flatten(key, val, flat, units, budget, str(path), 0)
        version = "5"
    if not flat:
        raise InputError("no numeric vectors in the MAT file", source=str(path))
    lengths = {k: v.size for k, v in flat.items()}
    names = list(flat)
    # For each channel, the time vectors of its length (in its own struct first).
    cand: dict[str, list[str]] = {}
    timeish = [n for n in names if _looks_like_time_name(n)]
    by_len: dict[int, list[str]] = {}
    for tn in timeish:
        by_len.setdefault(lengths[tn], []).append(tn)
    for n in names:
        same = [tn for tn in by_len.get(lengths[n], []) if tn != n]
        prefix = n.rsplit(".", 1)[0] if "." in n else ""
        same.sort(key=lambda tn: (not tn.startswith(prefix + ".") if prefix else False,
                                  tn.count(".")))
        cand[n] = same
    return RawData(str(path), "mat", names, units, flat.__getitem__, time_candidates=cand,
                   lengths=lengths, notes=[f"MATLAB v{version}"], close=flat.clear)


def _is_hdf5(path: Path) -> bool:
    with path.open("rb") as fh:
        fh.seek(512)
        return fh.read(4) == b"\x89HDF"


def _looks_like_time_name(name: str) -> bool:
    leaf = name.rsplit(".", 1)[-1].lower()
    return leaf in ("t", "time", "times", "timestamp", "timestamps", "zeit") or \
        "time" in leaf or leaf.startswith("t_")


def _flatten(prefix: str, val, flat: dict[str, np.ndarray], units: dict[str, str],
             budget: list[int], src: str, depth: int) -> None:
    """Numeric vectors of a loaded MAT variable as dotted names; N×k matrices as
    ``name[i]`` columns; a ``units`` struct of strings gives units of its siblings."""
    if depth > MAX_HDF5_DEPTH:
        raise InputError(f"structs nested deeper than {MAX_HDF5_DEPTH} levels at '{prefix}'",
                         source=src)
    if isinstance(val, dict):
        unit_map = None
        for k, v in val.items():
            if str(k).lower() in ("units", "unit") and isinstance(v, dict):
                unit_map = v
                continue
            _flatten(f"{prefix}.{k}", v, flat, units, budget, src, depth + 1)
        if unit_map:
            for k, u in unit_map.items():
                if isinstance(u, str) and f"{prefix}.{k}" in flat:
                    units[f"{prefix}.{k}"] = u
        return
    try:
        arr = np.asarray(val)
    except Exception:
        return
    if arr.dtype.kind not in "fiub" or arr.size < 2:
        return
    budget[0] -= arr.size * 8
    if budget[0] < 0:
        raise InputError(f"its arrays expand to more than {MAX_EXPANSION}x the file's size: "
                         "refused as a decompression bomb", source=src)
    if arr.ndim == 1:
        flat[prefix] = arr.astype(np.float64)
    elif arr.ndim == 2 and min(arr.shape) == 1:
        flat[prefix] = arr.reshape(-1).astype(np.float64)
    elif arr.ndim == 2 and min(arr.shape) <= 16:
        cols = arr if arr.shape[0] >= arr.shape[1] else arr.T
        for i in range(cols.shape[1]):
            flat[f"{prefix}[{i}]"] = cols[:, i].astype(np.float64)


def _mat73(path: Path, flat: dict[str, np.ndarray], units: dict[str, str]) -> None:
    """Read a MATLAB v7.3 file, refusing anything that reaches outside it.

    HDF5 can store a dataset's bytes in other files (external storage), point to other
    files (external links), assemble datasets from other files (virtual datasets) and
    link groups in loops.  A measurement file needs none of it, and following any of it
    would let a crafted file read other local files; so each is refused, by name."""
    import h5py

    src = str(path)
    budget = [allowance(path)]
    seen: set = set()
    count = [0]

    def refuse(where: str, what: str) -> None:
        raise InputError(f"MATLAB v7.3 (HDF5) object '/{where}' {what}; refused (a "
                         "measurement file must not point outside itself)", source=src)

    def child(group, key: str, where: str):
        link = group.get(key, getlink=True)
        if isinstance(link, h5py.ExternalLink):
            refuse(where, f"is an external link to '{link.filename}'")
        if link is None:
            return None
        try:
            obj = group.get(key)
        except (KeyError, OSError, RuntimeError, ValueError):
            obj = None
        if obj is None:
            if isinstance(link, h5py.SoftLink):
                raise InputError(f"MATLAB v7.3 (HDF5) soft link '/{where}' -> '{link.path}' "
                                 "leads nowhere or in a loop", source=src)
            return None
        return obj

    def visit(prefix: str, obj, depth: int) -> None:
        count[0] += 1
        if count[0] > MAX_HDF5_OBJECTS:
            raise InputError(f"more than {MAX_HDF5_OBJECTS} HDF5 objects; not a measurement "
                             "file", source=src)
        if depth > MAX_HDF5_DEPTH:
            raise InputError(f"HDF5 groups nested deeper than {MAX_HDF5_DEPTH} levels at "
                             f"'/{prefix.replace('.', '/')}'", source=src)
        key = (obj.id.fileno, h5py.h5o.get_info(obj.id).addr) if hasattr(obj, "id") else None
        if isinstance(obj, h5py.Group):
            if key in seen:
                raise InputError(f"HDF5 group '/{prefix.replace('.', '/')}' links back to a "
                                 "group already read (a loop)", source=src)
            seen.add(key)
            unit_map = None
            for k in obj:
                if k.startswith("#"):
                    continue
                where = f"{prefix}/{k}".lstrip("/").replace(".", "/") if prefix else k
                sub = child(obj, k, where)
                if sub is None:
                    continue
                if k.lower() in ("units", "unit") and isinstance(sub, h5py.Group):
                    unit_map = sub
                    continue
                visit(f"{prefix}.{k}" if prefix else k, sub, depth + 1)
            if unit_map is not None:
                for k in unit_map:
                    full = f"{prefix}.{k}" if prefix else k
                    sub = child(unit_map, k, f"{prefix}/units/{k}")
                    u = _mat73_string(sub, budget) if isinstance(sub, h5py.Dataset) else None
                    if u and full in flat:
                        units[full] = u
            return
        if not isinstance(obj, h5py.Dataset):
            return
        where = prefix.replace(".", "/")
        _safe_dataset(obj, where, refuse)
        cls = obj.attrs.get("MATLAB_class", b"")
        cls = cls.decode(errors="replace") if isinstance(cls, bytes) else str(cls)
        if cls in ("char", "cell", "struct") or obj.dtype.kind not in "fiub":
            return
        _spend(budget, obj, src, where)
        # MATLAB stores arrays column-major, so h5py sees them transposed.
        _flatten(prefix, np.asarray(obj[()]).T, flat, units, [2**62], src, 0)

    with h5py.File(path, "r") as fh:
        visit("", fh, 0)


def _safe_dataset(ds, where: str, refuse) -> None:
    if ds.external:
        files = ", ".join(str(e[0]) for e in ds.external[:3])
        refuse(where, f"keeps its data in external file(s) {files}")
    if ds.is_virtual:
        try:
            files = ", ".join(sorted({str(v.file_name) for v in ds.virtual_sources()})[:3])
        except Exception:
            files = "other files"
        refuse(where, f"is a virtual dataset assembled from {files}")


def _spend(budget: list[int], ds, src: str, where: str) -> None:
    # A dataset's size is its shape times its item size, whatever its chunks compress to
    # (and unwritten chunks read as the fill value): bounded before reading.
    need = int(np.prod(ds.shape, dtype=np.float64)) * max(8, ds.dtype.itemsize)
    budget[0] -= need
    if budget[0] < 0:
        raise InputError(f"dataset '/{where}' would expand to {need / 2**20:.0f} MB, beyond "
                         f"{MAX_EXPANSION}x the file's size: refused as a decompression bomb",
                         source=src)


def _mat73_string(ds, budget: list[int]) -> str | None:
    try:
        cls = ds.attrs.get("MATLAB_class", b"")
        if (cls.decode() if isinstance(cls, bytes) else cls) != "char" or ds.size > 256:
            return None
        _safe_dataset(ds, "", lambda w, what: (_ for _ in ()).throw(ValueError(what)))
        return "".join(chr(int(c)) for c in np.asarray(ds[()]).reshape(-1))
    except (TypeError, ValueError, AttributeError, OverflowError, OSError):
        return None
