"""Records read out of core (rollid.io.ondisk): the same samples, notes and results as
read into memory, whatever the chunk sizes (a chunk boundary that drops or repeats a
sample fails these tests)."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from asammdf import MDF, Signal

from rollid.identify import identify_record
from rollid.io import formats, ondisk, read_records, results_dict
from rollid.model import RollModel
from rollid.testing import linear_drive

ROLES = ("t", "ay", "roll_rate", "roll_angle", "speed")


@pytest.fixture(scope="module")
def drive():
    return linear_drive(RollModel(150.0, 10.0, 1.2), fs=100.0, duration=60.0, oversample=4)


@pytest.fixture
def tiny(monkeypatch):
    """Blocks and chunks of a few samples, so that every boundary is crossed often (and the
    reader's temporaries are mapped files from 98 samples on)."""
    monkeypatch.setattr(ondisk, "BLOCK", 97)
    monkeypatch.setattr(ondisk, "SCRATCH_IN_MEMORY", 97)
    monkeypatch.setattr(formats, "PARQUET_BATCH", 53)
    monkeypatch.setattr(formats, "CSV_CHUNK", 101)
    monkeypatch.setattr(formats, "MDF_RECORDS", 997)


def _columns(drive, rng=None):
    n = drive.t.size
    cols = {"t": drive.t.copy(), "ay": drive.ay / 9.80665, "roll_rate": np.degrees(drive.roll_rate),
            "roll_angle": drive.roll_angle.copy(), "speed": np.full(n, 20.0)}
    if rng is not None:   # something for the per-channel checks to find
        cols["ay"][100:103] = np.nan
        cols["roll_rate"][500:520] = cols["roll_rate"].max()
    return cols


def _parquet(path, cols, row_group_size=None):
    units = {"t": "s", "ay": "g", "roll_rate": "deg/s", "roll_angle": "rad", "speed": "m/s"}
    fields = [pa.field(k, pa.float64(), metadata={"unit": units[k]}) for k in cols]
    pq.write_table(pa.Table.from_arrays([pa.array(v) for v in cols.values()],
                                        schema=pa.schema(fields)), path,
                   row_group_size=row_group_size)


def _mf4(path, cols):
    units = {"ay": "g", "roll_rate": "deg/s", "roll_angle": "rad", "speed": "m/s"}
    mdf = MDF(version="4.10")
    mdf.append([Signal(cols[k], cols["t"], name=k, unit=units[k]) for k in units])
    mdf.save(path, overwrite=True)
    mdf.close()


def _csv(path, cols):
    units = {"t": "s", "ay": "g", "roll_rate": "deg/s", "roll_angle": "rad", "speed": "m/s"}
    with open(path, "w") as fh:
        fh.write(",".join(f"{k} [{units[k]}]" for k in cols) + "\n")
        for row in zip(*cols.values(), strict=True):
            fh.write(",".join("" if math.isnan(v) else repr(float(v)) for v in row) + "\n")


def _same_records(a, b):
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        for role in ROLES:
            x, y = getattr(ra, role), getattr(rb, role)
            assert x.size == y.size, role
            np.testing.assert_array_equal(x, y, err_msg=role)
        assert ra.meta["notes"] == rb.meta["notes"]
        assert ra.meta["warnings"] == rb.meta["warnings"]
        assert ra.units == rb.units and ra.channels == rb.channels


def _mapped(rec) -> bool:
    return all(ondisk.is_mapped(getattr(rec, role)) for role in ROLES)


@pytest.mark.parametrize("fmt", ["parquet", "parquet-one-group", "parquet-groups", "mf4",
                                 "csv"])
@pytest.mark.parametrize("odd", [False, True])
def test_out_of_core_reads_the_same_record(tmp_path, drive, tiny, fmt, odd):
    cols = _columns(drive, np.random.default_rng(1) if odd else None)
    path = tmp_path / f"d.{fmt.split('-')[0]}"
    {"parquet": lambda: _parquet(path, cols),
     "parquet-one-group": lambda: _parquet(path, cols, row_group_size=10**9),
     "parquet-groups": lambda: _parquet(path, cols, row_group_size=17),
     "mf4": lambda: _mf4(path, cols), "csv": lambda: _csv(path, cols)}[fmt]()
    whole = read_records(path, memory_budget=None)
    assert not any(ondisk.is_mapped(r.ay) for r in whole)
    out = read_records(path, memory_budget=0)
    assert all(_mapped(r) for r in out)
    _same_records(out, whole)
    # the chunks cover every sample once: the file's own samples, in order
    n = drive.t.size
    if not odd:
        assert out[0].t.size == n
        np.testing.assert_array_equal(out[0].t, cols["t"])
        np.testing.assert_allclose(out[0].ay, cols["ay"] * 9.80665, rtol=1e-15)
    else:
        assert any("NaN" in note for note in out[0].meta["notes"])
        assert any("saturated" in w for w in out[0].meta["warnings"])


def test_resampled_out_of_core(tmp_path, drive, tiny):
    """A jittered time base is resampled block by block onto the same grid."""
    cols = _columns(drive)
    cols["t"] = cols["t"] + 0.002 * np.sin(np.arange(cols["t"].size))   # 20 % jitter
    path = tmp_path / "j.parquet"
    _parquet(path, cols)
    whole, out = read_records(path, memory_budget=None), read_records(path, memory_budget=0)
    assert any("resampled" in n for n in out[0].meta["notes"])
    assert _mapped(out[0])
    _same_records(out, whole)


def test_budget_decides(tmp_path, drive):
    cols = _columns(drive)
    path = tmp_path / "d.parquet"
    _parquet(path, cols)
    nbytes = 8 * len(cols) * drive.t.size
    assert not ondisk.is_mapped(read_records(path, memory_budget=nbytes)[0].ay)
    assert ondisk.is_mapped(read_records(path, memory_budget=nbytes - 1)[0].ay)


def test_identify_out_of_core_equals_in_memory(tmp_path, drive, monkeypatch):
    """The same identification from a mapped record: the same bytes in, the same code."""
    monkeypatch.setattr(ondisk, "BLOCK", 1000)
    monkeypatch.setattr(ondisk, "SCRATCH_IN_MEMORY", 1000)
    path = tmp_path / "d.parquet"
    _parquet(path, _columns(drive))
    rec_mem = read_records(path, memory_budget=None)[0]
    rec_disk = read_records(path, memory_budget=0)[0]
    assert _mapped(rec_disk)
    ondisk.release()
    a = results_dict(identify_record(rec_mem, methods=("rls", "smo", "oe")))
    ondisk.release()
    b = results_dict(identify_record(rec_disk, methods=("rls", "smo", "oe")))
    assert _flat(a) == _flat(b)


def _flat(d, prefix=""):
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}/{k}"))
    elif isinstance(d, list | tuple):
        for i, v in enumerate(d):
            out.update(_flat(v, f"{prefix}/{i}"))
    else:
        out[prefix] = "nan" if isinstance(d, float) and math.isnan(d) else d
    return out


def test_column_sink_spills_and_maps(tiny):
    parts = [np.arange(k, dtype=float) + 1000 * k for k in (30, 0, 90, 1, 200)]
    whole = np.concatenate(parts)
    for kw in ({"disk": False}, {"disk": False, "size": whole.size}, {"disk": True},
               {"disk": False, "spill": 800}):
        sink = ondisk.ColumnSink(**kw)
        for p in parts:
            sink.append(p)
        got = sink.finish()
        np.testing.assert_array_equal(got, whole)
        mapped = kw.get("disk") or "spill" in kw
        assert ondisk.is_mapped(got) == bool(mapped)
        if mapped:
            assert not got.flags.writeable
            ondisk.release()
            np.testing.assert_array_equal(got, whole)   # released pages come back intact


def test_scratch_is_writable_and_mapped_when_long(tiny):
    s = ondisk.scratch(500)
    assert ondisk.is_mapped(s) and s.flags.writeable
    s[:] = np.arange(500)
    ondisk.release()
    assert float(np.median(s, overwrite_input=True)) == 249.5
    assert not ondisk.is_mapped(ondisk.scratch(5))
