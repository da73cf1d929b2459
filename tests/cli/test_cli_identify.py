"""`rollid identify` end to end on a simulated drive written to a file."""

from __future__ import annotations

import pandas as pd
import pytest
from cli_helpers import read_one, read_results

from rollid.model import RollModel

TRUE = RollModel(200.0, 12.0, 1.4)   # the plant of conftest.drive


def test_identify_json_series_and_errors(cli, drive_file, tmp_path):
    j, s = tmp_path / "out.json", tmp_path / "series.parquet"
    code, out, err = cli("identify", drive_file, "--json", j, "--series", s, "--settle", "30",
                         "--J-xs", "500")
    assert code == 0, err
    assert err == ""                                # no progress bar when not a terminal
    # the channels picked and their units are always printed
    assert "'ay' [g, from the file" in out and "'roll_rate' [deg/s, from the file" in out
    for label in ("k1 [1/s²]", "damping ratio", "roll gradient [deg/g]", "roll gain at 1 Hz",
                  "settle time", "max |e_φ| [deg]", "RMS e_φ", "max |e_φ̇|", "c_e"):
        assert label in out
    data = read_one(j)
    for name in ("rls", "smo"):
        m = data["methods"][name]
        assert m["valid"] is True
        assert m["k1"] == pytest.approx(TRUE.k1, rel=0.01)
        assert m["k2"] == pytest.approx(TRUE.k2, rel=0.02)
        assert m["k"] == pytest.approx(TRUE.k, rel=0.01)
        e = m["errors"]
        assert e["t_from_s"] == 30.0
        assert e["max_abs_e_phi_deg"] < 0.05 and e["max_abs_e_phi_pct"] < 2.0
        assert e["max_abs_e_phidot_deg_s"] < 0.5
    series = pd.read_parquet(s)
    for col in ("t", "roll_angle_rls", "roll_angle_final_rls", "roll_rate_rls", "k1_rls",
                "k2_rls", "k_rls", "roll_angle_smo", "roll_angle_final_smo", "k1_smo"):
        assert col in series.columns
    assert len(series) == 6001


def test_identify_one_method_and_options(cli, drive_file, tmp_path):
    j = tmp_path / "rls.json"
    code, out, err = cli("identify", drive_file, "--method", "rls", "--forgetting", "constant",
                         "--lambda", "0.999", "--json", j)
    assert code == 0, err
    data = read_one(j)
    assert list(data["methods"]) == ["rls"]
    assert data["methods"]["rls"]["k1"] == pytest.approx(TRUE.k1, rel=0.05)


def test_identify_observer_with_given_k(cli, drive_file, tmp_path):
    j = tmp_path / "smo.json"
    code, _, err = cli("identify", drive_file, "--method", "smo", "--observer-k", "1.4",
                       "--json", j)
    assert code == 0, err
    m = read_one(j)["methods"]["smo"]
    assert m["k"] == 1.4 and m["k1"] == pytest.approx(TRUE.k1, rel=0.02)


def test_several_files_give_a_results_list(cli, drive_file, tmp_path):
    j, s = tmp_path / "all.json", tmp_path / "s.csv"
    code, out, err = cli("identify", drive_file, drive_file, "--method", "rls", "--json", j,
                         "--series", s)
    assert code == 0, err
    results = read_results(j)
    assert len(results) == 2
    assert (tmp_path / "s.1.csv").exists() and (tmp_path / "s.2.csv").exists()


def test_identify_writes_the_report(cli, drive_file, tmp_path):
    code, out, err = cli("identify", drive_file, "--report", tmp_path / "rep")
    assert code == 0, err
    assert (tmp_path / "rep" / "index.html").stat().st_size > 1000


def test_identify_reports_identifiability_and_model_used(cli, drive_file, tmp_path):
    j = tmp_path / "v.json"
    code, out, err = cli("identify", drive_file, "--json", j)
    assert code == 0, err
    data = read_one(j)
    assert data["identifiability"]["identifiable"] == "dynamic"
    assert data["identifiability"]["reasons"]
    for m in data["methods"].values():
        assert m["identifiable"] == "dynamic" and m["model_used"] == "dynamic"
        assert m["roll_gradient_used_deg_per_g"] == pytest.approx(
            TRUE.roll_gradient_deg_per_g, rel=0.01)
    assert "identifiable: dynamic" in out and "model used for φ" in out


def test_imu_frame_flips_the_lateral_axis(cli, drive, tmp_path):
    # the same drive logged by a sensor whose y axis points right (FRD)
    from rollid.io import write_table

    path = tmp_path / "frd.csv"
    write_table(path, pd.DataFrame({"t": drive.t, "acc_y": -drive.ay, "gyro_x": drive.roll_rate}),
                {"t": "s", "acc_y": "m/s^2", "gyro_x": "rad/s"}, {})
    j = tmp_path / "frd.json"
    code, out, err = cli("identify", path, "--ay", "acc_y", "--roll-rate", "gyro_x",
                         "--imu-frame", "FRD", "--method", "rls", "--json", j)
    assert code == 0, err
    assert "--imu-frame FRD: ISO 8855 a_y = -'acc_y'" in out
    m = read_one(j)["methods"]["rls"]
    assert m["k1"] == pytest.approx(TRUE.k1, rel=0.01) and m["k"] == pytest.approx(TRUE.k,
                                                                                   rel=0.01)


@pytest.mark.parametrize("args, message", [
    (("--skew", "soon"), "--skew must be 'auto' or a delay in ms"),
    (("--imu-frame", "FRX"), "--imu-frame"),
    (("--imu-frame", "FLD"), "right-handed"),
])
def test_bad_real_data_options(cli, drive_file, args, message):
    code, out, err = cli("identify", drive_file, *args)
    assert code == 2
    assert message in err and "Traceback" not in err


def test_observer_nominal_values(cli, drive_file, tmp_path):
    j = tmp_path / "nom.json"
    code, _, err = cli("identify", drive_file, "--method", "smo", "--observer-k", "1.4",
                       "--k1-nominal", "150", "--k2-nominal", "8", "--json", j)
    assert code == 0, err
    m = read_one(j)["methods"]["smo"]
    assert m["k1"] == pytest.approx(TRUE.k1, rel=0.02)
    assert m["diagnostics"]["k1_nominal"] == 150.0 and m["diagnostics"]["k2_nominal"] == 8.0
    code, _, err = cli("identify", drive_file, "--k1-nominal", "-3")
    assert code == 2 and "--k1-nominal must be positive" in err


def test_flip_and_a_named_sign_mistake(cli, drive, tmp_path):
    from rollid.io import write_table

    path = tmp_path / "flipped.csv"
    write_table(path, pd.DataFrame({"t": drive.t, "ay": -drive.ay, "roll_rate": drive.roll_rate}),
                {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"}, {})
    j = tmp_path / "f.json"
    code, out, err = cli("identify", path, "--method", "rls", "--json", j)
    assert code == 0, err
    data = read_one(j)
    assert any(n.startswith("sign convention:") for n in data["preprocessing_notes"])
    assert "sign convention:" in out and "--flip ay" in out
    code, out, err = cli("identify", path, "--method", "rls", "--flip", "ay", "--json", j)
    assert code == 0, err
    data = read_one(j)
    assert "--flip: ay = -'ay'" in data["record"]["notes"]
    assert not any(n.startswith("sign convention:") for n in data["preprocessing_notes"])
    assert data["methods"]["rls"]["k1"] == pytest.approx(TRUE.k1, rel=0.01)
    code, _, err = cli("identify", path, "--flip", "speed")
    assert code == 2 and "--flip wants one of ay, roll_rate, roll_angle" in err


def test_observer_k_source_is_stated(cli, drive_file, tmp_path):
    j = tmp_path / "k.json"
    code, out, err = cli("identify", drive_file, "--json", j)
    assert code == 0, err
    m = read_one(j)["methods"]["smo"]
    assert m["k_source"] == "Method 1's final estimate over the whole record (not causal)"
    assert "RLS final (non-causal)" in out and "this observer run is not causal" in out
    code, out, err = cli("identify", drive_file, "--observer-k", "rls-online", "--json", j)
    assert code == 0, err
    m = read_one(j)["methods"]["smo"]
    assert m["k_source"] == "Method 1's estimate as it evolved (causal)"
    assert m["valid"] and m["k1"] == pytest.approx(TRUE.k1, rel=0.02)
    assert "RLS online" in out and "not causal" not in out


def test_observer_that_did_not_run_says_so(cli, tmp_path):
    # no lateral excitation worth the name: Method 1 has no estimate, the observer no k
    import numpy as np

    from rollid.io import write_table

    t = np.arange(0.0, 30.0, 0.01)
    rng = np.random.default_rng(3)
    path = tmp_path / "noise.csv"
    write_table(path, pd.DataFrame({"t": t, "ay": 0.4 * rng.standard_normal(t.size),
                                    "roll_rate": 0.01 * rng.standard_normal(t.size)}),
                {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"}, {})
    j = tmp_path / "n.json"
    code, out, err = cli("identify", path, "--json", j)
    assert code == 0, err
    m = read_one(j)["methods"]["smo"]
    assert not m["valid"] and m["k1"] is None     # seeded noise: Method 1 has nothing
    assert m["k_source"].startswith("none: Method 1 had no estimate")
    assert "this observer run is not causal" not in out
