"""Every format: written with the format's own library, read by rollid, same samples and units."""

from __future__ import annotations

import csv
import gzip
import math

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import scipy.io
from asammdf import MDF, Signal

from rollid.io import read_record

DEG = math.pi / 180


def _signals(drive):
    # File values in non-SI units, to check the conversion too.
    return {"t": drive.t, "ay": drive.ay / 9.80665, "roll_rate": drive.roll_rate / DEG,
            "roll_angle": drive.roll_angle / DEG}


def _check(rec, drive, *, rtol=1e-12, units=("g", "deg/s", "deg")):
    np.testing.assert_allclose(rec.t, drive.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.ay, drive.ay, rtol=rtol, atol=1e-15)
    np.testing.assert_allclose(rec.roll_rate, drive.roll_rate, rtol=rtol, atol=1e-15)
    np.testing.assert_allclose(rec.roll_angle, drive.roll_angle, rtol=rtol, atol=1e-15)
    assert (rec.units["ay"], rec.units["roll_rate"], rec.units["roll_angle"]) == units
    assert any("no resampling" in n for n in rec.meta["notes"])


@pytest.mark.parametrize("gz", [False, True])
def test_csv_units_in_header(tmp_path, drive, gz, digest):
    s = _signals(drive)
    path = tmp_path / ("d.csv.gz" if gz else "d.csv")
    rows = [["t [s]", "ay [g]", "roll_rate [deg/s]", "roll_angle [deg]"]]
    rows += [[repr(float(v)) for v in r] for r in zip(*(s[k] for k in s), strict=True)]
    opener = gzip.open if gz else open
    with opener(path, "wt", newline="") as fh:
        csv.writer(fh).writerows(rows)
    before = digest(path)
    rec = read_record(path)
    _check(rec, drive)
    assert rec.channels == {"t": "t", "ay": "ay", "roll_rate": "roll_rate",
                            "roll_angle": "roll_angle"}
    assert digest(path) == before  # the input file is never modified


def test_csv_units_row_semicolon_decimal_comma(tmp_path, drive):
    s = _signals(drive)
    path = tmp_path / "export.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, delimiter=";")
        w.writerow(["Zeit", "a_y", "RollRate", "phi"])
        w.writerow(["s", "g", "deg/s", "deg"])
        for r in zip(*(s[k] for k in s), strict=True):
            w.writerow([repr(float(v)).replace(".", ",") for v in r])
    rec = read_record(path)
    _check(rec, drive)
    assert rec.channels["ay"] == "a_y" and rec.channels["roll_rate"] == "RollRate"


def test_parquet_field_metadata(tmp_path, drive):
    s = _signals(drive)
    units = {"t": "s", "ay": "g", "roll_rate": "deg/s", "roll_angle": "deg"}
    fields = [pa.field(k, pa.float64(), metadata={"unit": units[k]}) for k in s]
    table = pa.Table.from_arrays([pa.array(v) for v in s.values()], schema=pa.schema(fields))
    path = tmp_path / "d.parquet"
    pq.write_table(table, path)
    _check(read_record(path), drive)


@pytest.mark.parametrize("version", ["4.10", "3.30"])
def test_mdf_channel_units(tmp_path, drive, version):
    s = _signals(drive)
    units = {"ay": "g", "roll_rate": "deg/s", "roll_angle": "deg"}
    mdf = MDF(version=version)
    mdf.append([Signal(s[k], drive.t, name=k, unit=units[k]) for k in units])
    path = tmp_path / ("d.mf4" if version.startswith("4") else "d.mdf")
    mdf.save(path, overwrite=True)
    mdf.close()
    rec = read_record(path)
    _check(rec, drive)
    assert rec.meta["format"] == "mdf"


def test_mdf_multirate_is_interpolated(tmp_path, drive):
    # roll rate in its own group at half the rate: onto the 100 Hz grid by linear interpolation
    s = _signals(drive)
    mdf = MDF(version="4.10")
    mdf.append([Signal(s["ay"], drive.t, name="Car.ay", unit="g")])
    mdf.append([Signal(s["roll_rate"][::2], drive.t[::2], name="Car.RollVel", unit="deg/s")])
    path = tmp_path / "multi.mf4"
    mdf.save(path, overwrite=True)
    mdf.close()
    rec = read_record(path)
    assert rec.fs == pytest.approx(100.0)
    np.testing.assert_allclose(rec.ay, drive.ay[: rec.n], rtol=1e-9, atol=1e-12)
    expect = np.interp(rec.t, drive.t[::2], drive.roll_rate[::2])
    np.testing.assert_allclose(rec.roll_rate, expect, rtol=1e-12, atol=1e-15)
    assert any("multi-rate" in n for n in rec.meta["notes"])
    assert rec.channels["ay"] == "Car.ay" and rec.channels["roll_rate"] == "Car.RollVel"


def _write_erg(path, columns, types, units, byteorder="<"):
    """An ERG pair in the documented layout: a 16-byte header, then one record per
    time step with the channels in File.At order; the .erg.info describes them."""
    np_types = {"Double": "f8", "Float": "f4", "Int": "i4", "4 Bytes": "V4"}
    dtype = np.dtype([(n, byteorder + np_types[types[n]] if types[n] != "4 Bytes" else "V4")
                      for n in columns])
    n = len(next(v for v in columns.values() if v is not None))
    rec = np.zeros(n, dtype=dtype)
    for name, values in columns.items():
        if values is not None:
            rec[name] = values
    with open(path, "wb") as fh:
        fh.write(b"CM-ERG\x00\x00" + bytes(8))
        fh.write(rec.tobytes())
    lines = ["#INFOFILE1.1 - Do not remove this line!", "File.Format = erg",
             "File.ByteOrder = " + ("LittleEndian" if byteorder == "<" else "BigEndian"),
             "Comment:", "\ttest file", "\twritten by the rollid tests"]
    for i, name in enumerate(columns, 1):
        lines += [f"File.At.{i}.Name = {name}", f"File.At.{i}.Type = {types[name]}"]
    for name, unit in units.items():
        lines.append(f"Quantity.{name}.Unit = {unit}")
    (path.parent / (path.name + ".info")).write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("byteorder", ["<", ">"])
def test_erg_pair(tmp_path, drive, byteorder):
    cols = {"Time": drive.t, "Car.ay": drive.ay, "pad": None,
            "Car.RollVel": drive.roll_rate.astype(np.float32), "Car.Roll": drive.roll_angle}
    types = {"Time": "Double", "Car.ay": "Double", "pad": "4 Bytes", "Car.RollVel": "Float",
             "Car.Roll": "Double"}
    units = {"Time": "s", "Car.ay": "m/s^2", "Car.RollVel": "rad/s", "Car.Roll": "rad"}
    path = tmp_path / "run.erg"
    _write_erg(path, cols, types, units, byteorder)
    rec = read_record(path)
    np.testing.assert_array_equal(rec.ay, drive.ay)
    np.testing.assert_array_equal(rec.roll_rate, drive.roll_rate.astype(np.float32))
    np.testing.assert_array_equal(rec.roll_angle, drive.roll_angle)
    assert rec.units == {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad"}
    assert rec.channels["roll_rate"] == "Car.RollVel"


def test_mat_v5_struct_with_units(tmp_path, drive):
    s = _signals(drive)
    data = {"time": s["t"], "ay": s["ay"], "roll_rate": s["roll_rate"],
            "roll_angle": s["roll_angle"],
            "units": {"time": "s", "ay": "g", "roll_rate": "deg/s", "roll_angle": "deg"}}
    path = tmp_path / "d.mat"
    scipy.io.savemat(path, {"meas": data})
    rec = read_record(path, time="meas.time", ay="meas.ay", roll_rate="meas.roll_rate",
                      roll_angle="meas.roll_angle")
    _check(rec, drive)


def test_mat_v5_flat_column_vectors(tmp_path, drive):
    path = tmp_path / "flat.mat"
    scipy.io.savemat(path, {"t": drive.t[:, None], "ay": drive.ay[:, None],
                            "roll_rate": drive.roll_rate[:, None]})
    rec = read_record(path)
    np.testing.assert_array_equal(rec.roll_rate, drive.roll_rate)
    assert rec.units["roll_rate"] == "rad/s"   # rollid's own names: SI, and it says so
    assert any("assumed" in p for p in rec.meta["picked"])


def test_mat_v73_hdf5(tmp_path, drive):
    s = _signals(drive)
    path = tmp_path / "d73.mat"
    # The layout MATLAB's save -v7.3 uses: a 512-byte user block, then HDF5 with
    # datasets stored transposed (a 1xN row vector is an (N, 1) dataset).
    with h5py.File(path, "w", userblock_size=512) as fh:
        g = fh.create_group("meas")
        g.attrs["MATLAB_class"] = np.bytes_("struct")
        for k in ("t", "ay", "roll_rate", "roll_angle"):
            ds = g.create_dataset(k, data=s[k].reshape(-1, 1))
            ds.attrs["MATLAB_class"] = np.bytes_("double")
        u = g.create_group("units")
        for k, unit in (("ay", "g"), ("roll_rate", "deg/s"), ("roll_angle", "deg")):
            ds = u.create_dataset(k, data=np.array([ord(c) for c in unit],
                                                   dtype=np.uint16).reshape(-1, 1))
            ds.attrs["MATLAB_class"] = np.bytes_("char")
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, written by the rollid tests".ljust(116))
    rec = read_record(path, time="meas.t", ay="meas.ay", roll_rate="meas.roll_rate",
                      roll_angle="meas.roll_angle", units={"t": "s"})
    _check(rec, drive)


def test_mat_multirate_channels_find_their_own_time(tmp_path, drive):
    # roll rate logged at half the rate with its own time vector in the same struct
    path = tmp_path / "mr.mat"
    scipy.io.savemat(path, {"log": {"time": drive.t, "ay": drive.ay,
                                    "time_rr": drive.t[::2], "roll_rate": drive.roll_rate[::2]}})
    rec = read_record(path, time="log.time", ay="log.ay", roll_rate="log.roll_rate")
    np.testing.assert_allclose(rec.roll_rate, np.interp(rec.t, drive.t[::2], drive.roll_rate[::2]),
                               rtol=1e-9, atol=1e-12)
    assert any("on its own time 'log.time_rr'" in n for n in rec.meta["notes"])
