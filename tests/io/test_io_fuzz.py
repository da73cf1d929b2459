"""Fuzzing every reader: corrupted, truncated, hostile files.

For each format a small valid file is corrupted (truncation, byte flips, garbage
inserted; for text also huge values, NaN blocks and odd headers; for HDF5 hostile
structures).  Whatever comes out, reading must either succeed or raise one
:class:`InputError` whose one-line message names the file — never another exception
(which the CLI would show as a traceback), never a hang, never a file left in the
temporary folder, never a changed input.

Hypothesis runs derandomized with a fixed, small number of examples per format so the
suite is deterministic and fast in CI (a few seconds in all).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import gzip
import hashlib
import shutil
import signal
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rollid.io import formats as fmts
from rollid.io import read_records, write_table
from rollid.record import InputError

FUZZ = settings(max_examples=12, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow, HealthCheck.data_too_large])
#: Longest a single read may take before it counts as a hang [s].
HANG_S = 20


def _signals(n=600, fs=100.0):
    t = np.arange(n) / fs
    ay = 3.0 * np.sin(2 * np.pi * 0.5 * t) + np.sin(2 * np.pi * 1.3 * t)
    rr = 0.05 * np.cos(2 * np.pi * 0.5 * t + 0.3)
    return t, ay, rr


def _table():
    t, ay, rr = _signals()
    return pd.DataFrame({"t": t, "ay": ay, "roll_rate": rr, "speed": np.full(t.size, 20.0)})


_UNITS = {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "speed": "m/s"}


@functools.cache
def _originals() -> dict[str, bytes]:
    """The valid file of each format, as bytes (ERG: the data file; its .info is fixed).
    Not a fixture: hypothesis would print its value with every falsifying example."""
    d = Path(tempfile.mkdtemp(prefix="fuzz-orig-"))
    atexit.register(shutil.rmtree, d, ignore_errors=True)
    out = {}
    for suffix in ("csv", "csv.gz", "parquet", "mf4"):
        p = d / f"o.{suffix}"
        write_table(p, _table(), _UNITS)
        out[suffix] = p.read_bytes()
    t, ay, rr = _signals()
    import scipy.io

    scipy.io.savemat(d / "o.mat", {"t": t, "ay": ay, "roll_rate": rr})
    out["mat"] = (d / "o.mat").read_bytes()
    with h5py.File(d / "o73.mat", "w", userblock_size=512) as f:
        f["t"], f["ay"], f["roll_rate"] = t, ay, rr
    out["mat73"] = (d / "o73.mat").read_bytes()
    rows = np.column_stack([t, ay, rr]).astype("<f8")
    out["erg"] = b"\0" * fmts.ERG_HEADER_SIZE + rows.tobytes()
    return out


_ERG_INFO = "\n".join(["File.Format = erg", "File.ByteOrder = LittleEndian"] + [
    line for i, n in enumerate(["Time", "Car.ay", "Car.RollVel"], start=1)
    for line in (f"File.At.{i}.Name = {n}", f"File.At.{i}.Type = Double")]) + "\n"


@contextlib.contextmanager
def _deadline(seconds: int):
    def boom(*_):
        raise TimeoutError(f"reading took longer than {seconds} s (a hang)")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _check_read(path: Path, **options) -> None:
    """Read ``path``: success, or one InputError naming it; the input unchanged and the
    temporary folder left empty."""
    inputs = [q for q in path.parent.iterdir() if q.is_file()]
    before = {q: _digest(q) for q in inputs}
    tmp = Path(tempfile.mkdtemp(prefix="fuzz-tmp-"))
    old_tempdir = tempfile.tempdir
    tempfile.tempdir = str(tmp)
    try:
        with _deadline(HANG_S):
            try:
                recs = read_records(path, **options)
            except InputError as exc:
                msg = str(exc)
                assert str(path) in msg, msg
                assert "\n" not in msg, msg
            else:
                assert recs and all(r.n >= 2 for r in recs)
                for r in recs:
                    assert np.all(np.isfinite(r.ay)) and np.all(np.isfinite(r.roll_rate))
    finally:
        tempfile.tempdir = old_tempdir
        left = list(tmp.iterdir())
        for q in left:
            with contextlib.suppress(OSError):
                q.unlink() if q.is_file() else None
        with contextlib.suppress(OSError):
            tmp.rmdir()
    assert left == [], f"left in the temporary folder: {left}"
    assert {q: _digest(q) for q in inputs} == before, "an input file changed"


def _corrupt(data: bytes, cuts: st.DataObject) -> bytes:
    """Truncate, flip bytes and insert garbage, as drawn."""
    b = bytearray(data)
    kind = cuts.draw(st.sampled_from(["truncate", "flip", "insert", "mixed"]))
    if kind in ("truncate", "mixed"):
        b = b[: cuts.draw(st.integers(0, len(b)))]
    if kind in ("flip", "mixed") and b:
        for _ in range(cuts.draw(st.integers(1, 16))):
            i = cuts.draw(st.integers(0, len(b) - 1))
            b[i] ^= cuts.draw(st.integers(1, 255))
    if kind == "insert":
        i = cuts.draw(st.integers(0, len(b)))
        b[i:i] = cuts.draw(st.binary(min_size=1, max_size=64))
    return bytes(b)


def _write(tmp_path: Path, name: str, data: bytes) -> Path:
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    p = d / name
    p.write_bytes(data)
    if name.endswith(".erg"):
        (d / (name + ".info")).write_text(_ERG_INFO)
    return p


@pytest.mark.parametrize("fmt", ["csv", "csv.gz", "parquet", "mat", "mat73", "erg"])
@FUZZ
@given(data=st.data())
def test_corrupted_bytes(fmt, tmp_path, data):
    name = "f.mat" if fmt == "mat73" else f"f.{fmt}"
    _check_read(_write(tmp_path, name, _corrupt(_originals()[fmt], data)))


@settings(FUZZ, max_examples=8)   # asammdf opens slowly: fewer, same kinds of corruption
@given(data=st.data())
def test_corrupted_mdf(tmp_path, data):
    _check_read(_write(tmp_path, "f.mf4", _corrupt(_originals()["mf4"], data)))


_HUGE = st.sampled_from([1e308, -1e308, np.nan, np.inf, -np.inf, 1e30, 0.0, 5e-324])


@FUZZ
@given(col=st.sampled_from(["t", "ay", "roll_rate"]), start=st.integers(0, 599),
       length=st.integers(1, 600), value=_HUGE, gz=st.booleans())
def test_huge_values_and_nan_blocks(tmp_path, col, start, length, value, gz):
    table = _table()
    table.loc[start:start + length - 1, col] = value
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    p = d / ("v.csv.gz" if gz else "v.csv")
    text = table.to_csv(index=False).encode()
    p.write_bytes(gzip.compress(text) if gz else text)
    _check_read(p)


_CELL = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)


@FUZZ
@given(header=st.lists(_CELL, min_size=1, max_size=6),
       sep=st.sampled_from([",", ";", "\t", "|", " "]),
       extra=st.lists(_CELL, max_size=3))
def test_odd_headers(tmp_path, header, sep, extra):
    t, ay, rr = _signals(200)
    # The drawn names replace the first ones of a valid header: some files stay readable.
    cols = header + ["t", "ay", "roll_rate", "speed", "x", "y"][len(header):]
    lines = [sep.join(cols)] + [sep.join(extra)] * bool(extra)
    lines += [sep.join(f"{v:.6g}" for v in row[: len(cols)]) for row in
              zip(t, ay, rr, t, ay, rr, strict=True)]
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    p = d / "h.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    _check_read(p)


_HOSTILE = ["external_link", "soft_loop", "dangling_soft", "hard_loop", "external_storage",
            "virtual", "fill_bomb", "deep", "weird_class", "strings", "compound", "scalar",
            "empty", "wide_matrix"]


@FUZZ
@given(features=st.lists(st.sampled_from(_HOSTILE), min_size=1, max_size=4, unique=True),
       depth=st.integers(1, 80))
def test_hostile_hdf5(tmp_path, features, depth):
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    secret = d / "secret.txt"
    secret.write_bytes(b"secret" * 200)
    other = d / "other.h5"
    t, ay, rr = _signals()
    with h5py.File(other, "w") as f:
        f["ay"] = ay
    p = d / "hostile.mat"
    with h5py.File(p, "w") as f:
        g = f.create_group("s")
        g["t"], g["roll_rate"] = t, rr
        g["ay"] = ay
        for feat in features:
            if feat == "external_link":
                g["ext"] = h5py.ExternalLink(str(other), "/ay")
            elif feat == "soft_loop":
                g["a"], g["b"] = h5py.SoftLink("/s/b"), h5py.SoftLink("/s/a")
            elif feat == "dangling_soft":
                g["nowhere"] = h5py.SoftLink("/does/not/exist")
            elif feat == "hard_loop":
                g["back"] = g
            elif feat == "external_storage":
                g.create_dataset("leak", shape=(1200,), dtype="u1",
                                 external=[(str(secret), 0, 1200)])
            elif feat == "virtual":
                lay = h5py.VirtualLayout(shape=(600,), dtype="f8")
                lay[:] = h5py.VirtualSource(str(other), "ay", shape=(600,))
                g.create_virtual_dataset("vds", lay)
            elif feat == "fill_bomb":
                g.create_dataset("bomb", shape=(10**9,), dtype="f8", chunks=(10**6,))
            elif feat == "deep":
                h = f
                for _ in range(depth):
                    h = h.require_group("n")
                h["x"] = ay
            elif feat == "weird_class":
                g["ay"].attrs["MATLAB_class"] = np.arange(3)
            elif feat == "strings":
                g["name"] = np.bytes_("hello")
                g.create_group("units")["ay"] = np.frombuffer(b"m/s^2", dtype="u1")
            elif feat == "compound":
                g["rec"] = np.zeros(4, dtype=[("a", "f8"), ("b", "i4")])
            elif feat == "scalar":
                g["one"] = 1.0
            elif feat == "empty":
                g.create_dataset("none", shape=(0,), dtype="f8")
            elif feat == "wide_matrix":
                g["m"] = np.zeros((600, 40))
    _check_read(p, time="s.t", ay="s.ay", roll_rate="s.roll_rate")
