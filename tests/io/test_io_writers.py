"""Writers: units stored in-file (checked with each format's own library), metadata beside,
and the results files with their documented keys and columns."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from asammdf import MDF

from rollid.identify import identify_record
from rollid.io import read_record, results_dict, write_results, write_table
from rollid.record import Record

UNITS = {"t": "s", "ay": "g", "roll_rate": "deg/s", "roll_angle": "deg"}


@pytest.fixture
def table(drive):
    return pd.DataFrame({"t": drive.t, "ay": drive.ay / 9.80665,
                         "roll_rate": np.degrees(drive.roll_rate),
                         "roll_angle": np.degrees(drive.roll_angle), "gear": 3.0})


def _check_back(path, table, drive):
    rec = read_record(path)
    np.testing.assert_allclose(rec.ay, drive.ay, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(rec.roll_rate, drive.roll_rate, rtol=1e-12, atol=1e-15)
    assert rec.units["roll_rate"] == "deg/s" and rec.units["ay"] == "g"


@pytest.mark.parametrize("name", ["d.csv", "d.csv.gz"])
def test_csv_header_units_and_sidecar(tmp_path, table, drive, name):
    path = tmp_path / name
    files = write_table(path, table, UNITS, {"vehicle": "test car", "fs": 100.0})
    assert files == [path, tmp_path / (name + ".meta.json")]
    if name.endswith(".gz"):
        with gzip.open(path, "rt") as fh:
            header = fh.readline().strip()
    else:
        header = path.read_text().splitlines()[0]
    assert header == "t [s],ay [g],roll_rate [deg/s],roll_angle [deg],gear"
    back = pd.read_csv(path)
    np.testing.assert_array_equal(back["roll_rate [deg/s]"].to_numpy(), table.roll_rate)
    meta = json.loads(files[1].read_text())
    assert meta["metadata"] == {"vehicle": "test car", "fs": 100.0}
    assert meta["units"] == UNITS
    _check_back(path, table, drive)


def test_parquet_units_in_schema(tmp_path, table, drive):
    path = tmp_path / "d.parquet"
    write_table(path, table, UNITS, {"run": 7})
    schema = pq.read_schema(path)
    assert schema.field("roll_rate").metadata[b"unit"] == b"deg/s"
    assert json.loads(schema.metadata[b"rollid.metadata"]) == {"run": 7}
    assert pq.read_table(path).column_names == list(table.columns)
    _check_back(path, table, drive)


@pytest.mark.parametrize("name", ["d.mf4", "d.mf3"])
def test_mdf_channel_units(tmp_path, table, drive, name):
    path = tmp_path / name
    write_table(path, table, UNITS, {})
    with MDF(path) as mdf:
        sig = mdf.get("roll_rate")
        assert sig.unit == "deg/s"
        np.testing.assert_array_equal(sig.samples, table.roll_rate.to_numpy())
        np.testing.assert_array_equal(sig.timestamps, table.t.to_numpy())
        assert mdf.version.startswith("4" if name.endswith("mf4") else "3")
    _check_back(path, table, drive)


def test_write_table_refuses_what_it_cannot_write(tmp_path, table):
    with pytest.raises(ValueError, match="cannot write this format"):
        write_table(tmp_path / "d.xlsx", table, UNITS, {})
    with pytest.raises(ValueError, match="not in the table"):
        write_table(tmp_path / "d.csv", table, {"yaw": "deg"}, {})
    with pytest.raises(ValueError, match="MDF needs a time column"):
        write_table(tmp_path / "d.mf4", table.drop(columns="t"), {}, {})


@pytest.fixture(scope="module")
def identification(drive):
    rec = Record(t=drive.t, ay=drive.ay, roll_rate=drive.roll_rate, roll_angle=drive.roll_angle,
                 source="linear plant")
    return identify_record(rec)


def test_results_json_keys_and_values(tmp_path, identification, drive):
    path = tmp_path / "r.json"
    write_results(identification, path, settle=10.0, J_xs=500.0, m_s=1200.0)
    doc = json.loads(path.read_text())
    assert doc["schema"] == "rollid-results/1" and len(doc["results"]) == 1
    data = doc["results"][0]
    assert set(data["methods"]) == {"rls", "smo", "oe"}
    lo, hi = data["methods"]["oe"]["k1_ci95"]
    assert lo < data["methods"]["oe"]["k1"] < hi
    assert data["methods"]["oe"]["roll_gradient_deg_per_g_ci95"] == \
        identification["oe"].uncertainty["roll_gradient_deg_per_g_ci95"]
    for name, m in data["methods"].items():
        model = identification[name].model
        assert m["valid"] is True
        assert (m["k1"], m["k2"], m["k"]) == (model.k1, model.k2, model.k)
        assert m["f_n_Hz"] == pytest.approx(model.natural_frequency_hz)
        assert m["physical"]["c_e"] == pytest.approx(model.k1 * 500.0)
        assert m["physical"]["h_r"] == pytest.approx(model.k * 500.0 / 1200.0)
        errs = identification[name].errors(drive.roll_angle, drive.roll_rate, t_from=10.0)
        assert m["errors"]["max_abs_e_phi_deg"] == pytest.approx(errs.max_phi_deg)
        assert m["errors"]["t_from_s"] == 10.0
    assert data["record"]["reference_roll_angle"] is True


def test_results_without_reference_have_no_errors(drive):
    rec = Record(t=drive.t, ay=drive.ay, roll_rate=drive.roll_rate)
    data = results_dict(identify_record(rec, methods=("rls",)))
    assert data["methods"]["rls"]["errors"] is None and "k1" in data["methods"]["rls"]


@pytest.mark.parametrize("name", ["s.csv", "s.parquet"])
def test_series_columns(tmp_path, identification, name):
    path = tmp_path / name
    files = write_results(identification, series_path=path)
    assert path in files
    df = pd.read_csv(path) if name.endswith(".csv") else pd.read_parquet(path)
    expected = {"t", "ay", "roll_rate", "roll_angle_ref"}
    for m in ("rls", "smo", "oe"):
        expected |= {f"roll_angle_{m}", f"roll_angle_final_{m}", f"roll_angle_fused_{m}",
                     f"roll_rate_{m}", f"roll_rate_final_{m}", f"k1_{m}", f"k2_{m}", f"k_{m}"}
    assert set(df.columns) == expected
    res = identification["rls"]
    np.testing.assert_allclose(df["roll_angle_rls"], res.roll_angle, rtol=1e-15)
    np.testing.assert_allclose(df["roll_angle_fused_rls"], res.roll_angle_fused, rtol=1e-15)
    np.testing.assert_allclose(df["k1_rls"], res.k1, rtol=1e-15, equal_nan=True)
    units = json.loads((tmp_path / (name + ".meta.json")).read_text())["units"]
    assert units["roll_angle_final_smo"] == "rad" and units["k1_smo"] == "1/s^2"
