"""Hostile and broken files: each ends in one InputError naming the file, never elsewhere.

The issue-13 findings one by one (HDF5 reaching outside the file, gzip truncation,
decompression bombs, asammdf's temporary copies, epoch and millisecond time, 1e308 ...).
"""

from __future__ import annotations

import gzip
import os
import struct
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

from rollid.io import formats as fmts
from rollid.io import read_record, write_table
from rollid.record import InputError, Record, check_excitation


def _signals(n=3000, fs=100.0):
    t = np.arange(n) / fs
    ay = 3.0 * np.sin(2 * np.pi * 0.5 * t) + np.sin(2 * np.pi * 1.3 * t)
    rr = 0.05 * np.cos(2 * np.pi * 0.5 * t + 0.3)
    return t, ay, rr


def _refused(path, match=None, **kw) -> str:
    with pytest.raises(InputError) as info:
        read_record(path, **kw)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg
    if match:
        assert match in msg, msg
    return msg


# -- MATLAB v7.3 (HDF5) must not reach outside the file -----------------------------------

def _mat73(path: Path, build) -> Path:
    t, ay, rr = _signals()
    with h5py.File(path, "w") as f:
        f["t"], f["roll_rate"] = t, rr
        build(f, ay)
    return path


def test_hdf5_external_link_is_refused(tmp_path):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["ay"] = _signals()[1]
    p = _mat73(tmp_path / "ext.mat", lambda f, ay: f.__setitem__(
        "ay", h5py.ExternalLink(str(other), "/ay")))
    _refused(p, "external link")


def test_hdf5_external_storage_cannot_read_a_local_file(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"0123456789" * 3000)
    p = _mat73(tmp_path / "ext.mat", lambda f, ay: f.create_dataset(
        "ay", shape=(3000,), dtype="u1", external=[(str(secret), 0, 3000)]))
    msg = _refused(p, "external file")
    assert "secret.txt" in msg


def test_hdf5_virtual_dataset_is_refused(tmp_path):
    src = tmp_path / "src.h5"
    with h5py.File(src, "w") as f:
        f["ay"] = _signals()[1]
    layout = h5py.VirtualLayout(shape=(3000,), dtype="f8")
    layout[:] = h5py.VirtualSource(str(src), "ay", shape=(3000,))
    p = _mat73(tmp_path / "vds.mat", lambda f, ay: f.create_virtual_dataset("ay", layout))
    _refused(p, "virtual dataset")


def test_hdf5_loops_and_deep_nesting_are_refused(tmp_path):
    def loop(f, ay):
        g = f.create_group("s")
        g["ay"], g["back"] = ay, g
    _refused(_mat73(tmp_path / "loop.mat", loop), "loop")

    def soft(f, ay):
        f["ay"] = ay
        f["a"], f["b"] = h5py.SoftLink("/b"), h5py.SoftLink("/a")
    _refused(_mat73(tmp_path / "soft.mat", soft), "soft link")

    def deep(f, ay):
        g = f
        for _ in range(fmts.MAX_HDF5_DEPTH + 5):
            g = g.create_group("g")
        f["ay"] = ay
    _refused(_mat73(tmp_path / "deep.mat", deep), "nested deeper")


def test_hdf5_fill_value_bomb_is_refused(tmp_path):
    # 10^9 float64 of an unwritten chunked dataset: a tiny file that reads as 8 GB.
    p = _mat73(tmp_path / "bomb.mat", lambda f, ay: f.create_dataset(
        "ay", shape=(10**9,), dtype="f8", chunks=(10**6,)))
    assert p.stat().st_size < 1e6
    _refused(p, "decompression bomb")


def test_plain_hdf5_mat_still_reads(tmp_path):
    p = _mat73(tmp_path / "ok.mat", lambda f, ay: f.__setitem__("ay", ay))
    rec = read_record(p)
    assert rec.n == 3000


@pytest.mark.parametrize("content", [b"", b"\x00", b"MATLAB 5.0" + b"\x00" * 50])
def test_tiny_mat_files(tmp_path, content):
    p = tmp_path / "tiny.mat"
    p.write_bytes(content)
    _refused(p)


# -- gzip ------------------------------------------------------------------------------

def _gz_csv(tmp_path):
    t, ay, rr = _signals()
    plain = tmp_path / "d.csv"
    pd.DataFrame({"t": t, "ay": ay, "roll_rate": rr}).to_csv(plain, index=False)
    return gzip.compress(plain.read_bytes())


def test_truncated_gzip_is_one_line_exit_2(tmp_path, cli):
    data = _gz_csv(tmp_path)
    p = tmp_path / "trunc.csv.gz"
    p.write_bytes(data[: len(data) // 2])
    _refused(p, "truncated gzip")
    code, _, err = cli("identify", p)
    assert code == 2 and err.strip().count("\n") == 0 and "truncated gzip" in err


def test_corrupt_gzip_is_refused(tmp_path):
    data = bytearray(_gz_csv(tmp_path))
    for i in range(len(data) // 2, len(data) // 2 + 8):
        data[i] ^= 0xFF
    p = tmp_path / "bad.csv.gz"
    p.write_bytes(bytes(data))
    _refused(p, "gzip")


def test_decompression_bomb_is_bounded(tmp_path, monkeypatch):
    # The allowance is lowered so that the test stays small; the rule is the same.
    monkeypatch.setattr(fmts, "MIN_ALLOWANCE", 2 * 2**20)
    p = tmp_path / "bomb.csv.gz"
    with gzip.open(p, "wb", compresslevel=9) as f:
        f.write(b"t,ay,roll_rate\n")
        for _ in range(100):
            f.write(b"0,0,0\n" * 10_000)
    assert p.stat().st_size < 100_000
    _refused(p, "decompression bomb")


# -- MDF: asammdf's temporary copies, conversions, empty channels, time names --------------

@pytest.fixture
def mf4(tmp_path):
    t, ay, rr = _signals()
    p = tmp_path / "d.mf4"
    write_table(p, pd.DataFrame({"t": t, "ay": ay, "roll_rate": rr}),
                {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"})
    return p


def _unfinalised(src: Path, dst: Path, corrupt: bool) -> Path:
    b = bytearray(src.read_bytes())
    b[60:62] = struct.pack("<H", 1)       # id_unfin_flags: asammdf copies such files
    if corrupt:
        b = b[: len(b) // 3]
    dst.write_bytes(bytes(b))
    return dst


@pytest.mark.parametrize("corrupt", [False, True])
def test_unfinalised_mdf_leaves_no_temporary_copy(tmp_path, mf4, monkeypatch, capfd, corrupt):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr("tempfile.tempdir", None)
    p = _unfinalised(mf4, tmp_path / "u.mf4", corrupt)
    before = p.read_bytes()
    if corrupt:
        _refused(p, "MDF")
    else:
        assert read_record(p).n == 3000
    assert list(tmp.iterdir()) == []
    assert p.read_bytes() == before
    assert "Traceback" not in capfd.readouterr().err


def test_mdf_time_by_name(mf4):
    rec = read_record(mf4, time="t")         # rollid's own .mf4: the master is 'time'
    assert rec.n == 3000
    assert any("MDF master 'time'" in n for n in rec.meta["notes"])
    assert read_record(mf4, time="time").n == 3000
    msg = _refused(mf4, "MDF masters", time="clock")
    assert "'time'" in msg


def test_asammdf_prints_stay_off_stdout(mf4, monkeypatch, capsys):
    """asammdf prints to stdout (a timing line after long read loops, swallowed
    tracebacks); rollid's stdout may be ``--json -``: the reader sends them to stderr."""
    import asammdf

    def noisy(orig):
        def wrapped(*a, **k):
            print("asammdf says")
            return orig(*a, **k)
        return wrapped

    for name in ("select", "get"):
        monkeypatch.setattr(asammdf.MDF, name, noisy(getattr(asammdf.MDF, name)))
    rec = read_record(mf4)
    assert rec.n == 3000
    got = capsys.readouterr()
    assert "asammdf says" not in got.out and "asammdf says" in got.err


def _mdf_with(tmp_path, **sig) -> Path:
    from asammdf import MDF, Signal

    t, ay, rr = _signals()
    m = MDF(version="4.10")
    m.append([Signal(sig.get("ay", ay), sig.get("t_ay", t), name="ay", unit="m/s^2",
                     conversion=sig.get("conversion")),
              Signal(rr, t, name="roll_rate", unit="rad/s")])
    p = tmp_path / "c.mf4"
    m.save(p, overwrite=True)
    m.close()
    return p


def test_invalid_conversion_formula_is_refused(tmp_path):
    p = _mdf_with(tmp_path, conversion={"formula": "2*X +"})
    _refused(p, "conversion formula")


def test_conversion_silently_skipped_by_asammdf_is_caught(tmp_path, monkeypatch):
    # Without sympy asammdf returns the raw values for a formula numexpr cannot evaluate.
    import asammdf.blocks.v4_blocks as v4

    p = _mdf_with(tmp_path, conversion={"formula": "2*X"})
    assert read_record(p).ay.max() > 5.0          # applied: twice the 3+1 sine amplitudes
    p = _mdf_with(tmp_path, conversion={"formula": "twice(X)"})
    monkeypatch.setattr(v4, "lambdify", None)
    _refused(p, "conversion formula")


def test_empty_mdf_channel_is_refused(tmp_path):
    from asammdf import MDF, Signal

    t, ay, rr = _signals()
    m = MDF(version="4.10")
    m.append([Signal(rr, t, name="roll_rate", unit="rad/s")])
    m.append([Signal(np.zeros(0), np.zeros(0), name="ay", unit="m/s^2")])
    p = tmp_path / "e.mf4"
    m.save(p, overwrite=True)
    m.close()
    _refused(p, "no samples")


# -- Parquet metadata ------------------------------------------------------------------

@pytest.mark.parametrize("meta", [b"[1, 2]", b'{"ay": 5}', b"not json", b'{"ay": {"x": 1}}'])
def test_odd_rollid_units_metadata(tmp_path, meta):
    import pyarrow as pa
    import pyarrow.parquet as pq

    t, ay, rr = _signals()
    table = pa.table({"t": t, "ay": ay, "roll_rate": rr})
    p = tmp_path / "odd.parquet"
    pq.write_table(table.replace_schema_metadata({b"rollid.units": meta}), p)
    rec = read_record(p)
    assert rec.n == 3000
    assert any("rollid.units" in w for w in rec.meta["warnings"])


# -- plausibility in front of the core -----------------------------------------------------

def _csv(path, t, ay, rr, tcol="t"):
    pd.DataFrame({tcol: t, "ay": ay, "roll_rate": rr}).to_csv(path, index=False)
    return path


def test_time_in_ms_labelled_seconds(tmp_path):
    t, ay, rr = _signals()
    msg = _refused(_csv(tmp_path / "ms.csv", t * 1000, ay, rr, "t [s]"), "--unit t=ms")
    assert "steps by 10 s" in msg
    assert read_record(tmp_path / "ms.csv", units={"t": "ms"}).n == 3000


def test_epoch_nanoseconds(tmp_path):
    t, ay, rr = _signals()
    _refused(_csv(tmp_path / "ns.csv", (1.7e9 + t) * 1e9, ay, rr), "--unit t=ns")


def test_epoch_seconds_are_fine(tmp_path):
    t, ay, rr = _signals()
    rec = read_record(_csv(tmp_path / "ep.csv", 1.7e9 + t, ay, rr))
    assert rec.fs == pytest.approx(100.0, rel=1e-6)


@pytest.mark.parametrize("block", [slice(1000, 1100), slice(None)])
def test_huge_values_are_refused_not_nan(tmp_path, block):
    t, ay, rr = _signals()
    ay = ay.copy()
    ay[block] = 1e308
    _refused(_csv(tmp_path / "big.csv", t, ay, rr), "corrupt data")


def test_overflow_in_unit_conversion_is_refused(tmp_path):
    t, ay, rr = _signals()
    ay = ay.copy()
    ay[5] = 1e308      # in g: 9.8e308 overflows
    _refused(_csv(tmp_path / "g.csv", t, ay, rr), "overflows", units={"ay": "g"})


def test_excitation_check_cannot_overflow():
    t = np.arange(500) / 100.0
    rec = Record(t=t, ay=np.full(500, 1e300), roll_rate=np.sin(t))
    with pytest.raises(InputError, match="no lateral excitation"):
        check_excitation(rec)


def test_windows_too_small(cli, tmp_path):
    t, ay, rr = _signals()
    p = _csv(tmp_path / "d.csv", t, ay, rr)
    code, _, err = cli("identify", p, "--windows", "0.01")
    assert code == 2
    assert "--windows 0.01: a window must be at least 5 s" in err
    assert err.strip().count("\n") == 0


def test_duplicate_erg_channels_are_refused(tmp_path):
    t, ay, rr = _signals()
    p = tmp_path / "d.erg"
    rows = np.column_stack([t, ay, rr, ay]).astype("<f8")
    p.write_bytes(b"\0" * fmts.ERG_HEADER_SIZE + rows.tobytes())
    info = ["File.Format = erg", "File.ByteOrder = LittleEndian"]
    for i, n in enumerate(["Time", "Car.ay", "Car.RollVel", "Car.ay"], start=1):
        info += [f"File.At.{i}.Name = {n}", f"File.At.{i}.Type = Double"]
    (tmp_path / "d.erg.info").write_text("\n".join(info) + "\n")
    msg = _refused_any(p, "duplicate channel names")
    assert "'Car.ay' (File.At entrys 2, 4)" in msg or "2, 4" in msg


def _refused_any(path, match):
    with pytest.raises(InputError) as info:
        read_record(path)
    assert match in str(info.value)
    return str(info.value)


def test_duplicate_csv_columns_list_the_candidates(tmp_path):
    p = tmp_path / "dup.csv"
    p.write_text("t,ay,roll_rate,ay\n" + "".join(f"{i / 100},1,2,3\n" for i in range(100)))
    msg = _refused(p, "duplicate channel names")
    assert "'ay' (columns 2, 4)" in msg


# -- parsing ---------------------------------------------------------------------------

def test_decimal_comma_found_on_several_lines(tmp_path):
    # The last row holds integers only: the old rule looked at the last row alone.
    t, ay, rr = _signals(200)
    lines = ["t;ay;roll_rate"] + [f"{a:.4f};{b:.4f};{c:.5f}".replace(".", ",")
                                  for a, b, c in zip(t, ay, rr, strict=True)]
    lines.append("2;0;0")
    p = tmp_path / "eu.csv"
    p.write_text("\n".join(lines) + "\n")
    rec = read_record(p, check=False)
    assert rec.ay[:199] == pytest.approx(np.round(ay[:199], 4), abs=1e-9)


def test_wide_header_reads_only_the_used_columns(tmp_path):
    # 40 000 columns: the old header handling was quadratic (17 s); now about a second.
    t, ay, rr = _signals(200)
    zeros = ",0" * 40_000
    p = tmp_path / "wide.csv"
    rows = zip(t.tolist(), ay.tolist(), rr.tolist(), strict=True)
    p.write_text("t,ay,roll_rate" + "".join(f",x{i}" for i in range(40_000)) + "\n"
                 + "".join(f"{a},{b},{c}{zeros}\n" for a, b, c in rows))
    rec = read_record(p)
    assert rec.n == 200
    assert rec.ay == pytest.approx(ay, abs=0)


def test_reading_never_changes_the_input(tmp_path, mf4):
    before = mf4.read_bytes()
    read_record(mf4)
    assert mf4.read_bytes() == before
    assert not any(n.startswith("rollid-mdf-") for n in os.listdir(tmp_path))


# -- saturation judged on the samples that matter (issue 9, point 4) -----------------------

def test_step_run_in_at_rest_is_not_saturation(tmp_path):
    from rollid.sim import simulate

    run_ = simulate(manoeuvre="step", duration=20.0, fs=100.0)
    p = tmp_path / "step.csv"
    rec = run_.record
    write_table(p, pd.DataFrame({"t": rec.t, "ay": rec.ay, "roll_rate": rec.roll_rate,
                                 "roll_angle": rec.roll_angle}),
                {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad"})
    got = read_record(p)
    assert not any("saturated" in w for w in got.meta["warnings"]), got.meta["warnings"]


def test_real_clipping_at_1_ms2_is_still_flagged(tmp_path):
    t, ay, rr = _signals()
    rng = np.random.default_rng(3)
    ay = np.clip(ay + 0.02 * rng.standard_normal(t.size), -1.0, 1.0)
    got = read_record(_csv(tmp_path / "clip.csv", t, ay, rr))
    warn = " ".join(got.meta["warnings"])
    assert "saturated" in warn and "at 1;" in warn and "at -1 " in warn
