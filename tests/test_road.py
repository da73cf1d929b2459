"""Roll to the horizontal and road bank (rollid.road) on known truth: a synthetic drive, the
simulator on banked roads, and the KITTI INS drives read in place from ../shared/data."""

from __future__ import annotations

import numpy as np
import pytest

from rollid.identify import identify_record, road_step
from rollid.io import read_record
from rollid.road import (
    G,
    HorizonFilter,
    complementary_baseline,
    estimate_road,
    fit_bank,
    kinematic_roll,
)
from rollid.sim import simulate


def _synthetic(seed: int = 0, n: int = 6000, dt: float = 0.01):
    """Roll to the horizontal φ_h = body roll + bank, a gyro with bias and noise, and a
    kinematic roll disturbed by a low-frequency side-slip term and white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    body = np.radians(2.0) * np.sin(2 * np.pi * 0.4 * t) * np.sin(2 * np.pi * 0.03 * t)
    bank = np.radians(1.5) * np.sin(2 * np.pi * t / 25.0) + np.radians(1.0)
    phi_h = body + bank
    rate = np.gradient(phi_h, dt) + np.radians(0.2) + rng.normal(0, np.radians(0.1), n)
    side = np.radians(1.0) * np.sin(2 * np.pi * 0.4 * t + 1.0)      # v̇_y/g: fast, biased
    kin = phi_h + side + rng.normal(0, np.radians(0.5), n)
    return t, phi_h, rate, kin


def test_streaming_filter_is_chunk_invariant():
    t, _, rate, kin = _synthetic()
    hf = HorizonFilter(0.01)
    whole, _ = hf.process(kin, rate, hf.initial_state())
    state = hf.initial_state()
    parts = []
    for a, b in ((0, 1), (1, 250), (250, 251), (251, 6000)):
        out, state = hf.process(kin[a:b], rate[a:b], state)
        parts.append(out.roll_angle)
    np.testing.assert_array_equal(np.concatenate(parts), whole.roll_angle)


def test_smoother_beats_filter_and_baseline_on_known_truth():
    t, phi_h, rate, kin = _synthetic()
    hf = HorizonFilter(0.01)
    late = t > 5
    rms = lambda x: float(np.degrees(np.sqrt(np.mean((x - phi_h)[late] ** 2))))  # noqa: E731
    smooth = hf.smooth(kin, rate)
    online, _ = hf.process(kin, rate, hf.initial_state())
    # one forward pass gives both: the causal part is exactly what process() gives
    both = hf.filter_and_smooth(kin, rate)
    np.testing.assert_array_equal(both[0].roll_angle, online.roll_angle)
    np.testing.assert_array_equal(both[1].roll_angle, smooth.roll_angle)
    base = complementary_baseline(np.sin(kin) * G, rate, np.zeros_like(t),
                                  np.zeros_like(t), 0.01)
    # measured today: smoothed 0.23°, online 0.42°, baseline 0.43°
    assert rms(smooth.roll_angle) < 0.35
    assert rms(smooth.roll_angle) < 0.7 * rms(online.roll_angle)
    assert rms(smooth.roll_angle) < 0.65 * rms(base)
    # the bias state finds the gyro bias of 0.2 deg/s
    assert np.degrees(np.median(smooth.bias[late])) == pytest.approx(0.2, abs=0.05)
    assert np.all(np.isfinite(smooth.sigma)) and np.all(smooth.sigma > 0)


def test_kinematic_roll_sign_follows_iso8855():
    # left side up (positive roll) puts +g·sin φ on a left-pointing y axis
    phi = np.radians(3.0)
    assert kinematic_roll(np.array([G * np.sin(phi) + 20 * 0.1]), np.array([20.0]),
                          np.array([0.1]))[0] == pytest.approx(phi)


def test_static_joint_fit_separates_gradient_from_bank():
    rng = np.random.default_rng(3)
    dt, n = 0.05, 6000
    t = np.arange(n) * dt
    ay = 3.0 * np.sin(2 * np.pi * 0.05 * t) ** 3 + 0.3 * rng.normal(size=n).cumsum() / 50
    grad = np.radians(4.5) / G
    bank = np.radians(2.0) * np.sin(2 * np.pi * t / 40.0)
    phi_h = grad * ay + bank
    rate = np.gradient(phi_h, dt) + rng.normal(0, 1e-3, n)
    kin = phi_h + rng.normal(0, np.radians(0.5), n)
    fit = fit_bank(t, ay, rate, kin, None)
    assert np.degrees(fit.gradient) * G == pytest.approx(4.5, rel=0.02)
    assert np.degrees(np.sqrt(np.mean((fit.bank - bank) ** 2))) < 0.15


def test_sparse_spline_bases_equal_the_dense_basis():
    """The bank's B-spline basis and its derivative, built sparse (a dense one is ~O(T²)
    numbers: 1 h of 50 Hz view with 3 s knots would be 2 GB), are the dense evaluation of
    the identity-coefficient spline bit for bit, ends included."""
    from scipy.interpolate import BSpline

    from rollid.road import _spline_bases

    for span, n in ((100.0, 5001), (37.3, 1866), (2.0, 101)):
        t = np.linspace(0.0, span, n)
        basis, deriv, knots = _spline_bases(t, 3.0)
        dense = BSpline(knots, np.eye(knots.size - 4), 3)
        assert np.array_equal(basis.toarray(), dense(t))
        assert np.array_equal(deriv.toarray(), dense.derivative()(t))
        assert max(np.diff(basis.indptr)) <= 4 and max(np.diff(deriv.indptr)) <= 4


@pytest.fixture(scope="module")
def roads():
    dist = np.linspace(0, 3000, 301)
    bank = np.radians(2.0 * np.sin(2 * np.pi * dist / 300.0) + 1.5)   # crown + changing bank
    kw = dict(sensor="mems", fs=100, seed=1, duration=60.0)
    return simulate(**kw), simulate(bank_profile=(dist, bank), **kw)


def test_banked_road_gives_the_flat_road_model(roads):
    flat_run, bank_run = roads
    flat = identify_record(flat_run.record, methods=("rls",))["rls"].model
    res = identify_record(bank_run.record, methods=("rls",))
    model = res["rls"].model
    for name in ("k1", "k2", "k"):
        assert getattr(model, name) == pytest.approx(getattr(flat, name), rel=0.01), name
    truth = bank_run.table["bank_angle_true"].to_numpy()
    assert res.road is not None and res.road.applied
    assert np.degrees(np.sqrt(np.mean((res.road.bank - truth) ** 2))) < 0.3
    abs_truth = bank_run.table["roll_angle_abs_true"].to_numpy()
    assert np.degrees(np.sqrt(np.mean((res.road.roll_horizontal - abs_truth) ** 2))) < 0.5


def test_without_the_bank_step_the_banked_model_is_off(roads):
    # the effect the road step removes is real: the same drive with bank="off"
    flat_run, bank_run = roads
    flat = identify_record(flat_run.record, methods=("rls",))["rls"].model
    off = identify_record(bank_run.record, methods=("rls",), bank="off")["rls"].model
    assert off is None or abs(off.k1 / flat.k1 - 1) > 0.05


def test_no_yaw_rate_says_bank_cannot_be_separated(roads):
    rec = roads[1].record.replace(yaw_rate=None)
    same, est, notes = road_step(rec)
    assert same is rec and est is None
    assert any("cannot be separated" in n for n in notes)


KITTI_DRIVES = ("2011_09_26_drive_0005", "2011_09_26_drive_0019", "2011_09_30_drive_0034")


@pytest.mark.parametrize("drive", KITTI_DRIVES)
def test_kitti_roll_to_the_horizontal(shared_data, drive):
    path = shared_data / "real" / "kitti_oxts" / f"{drive}_oxts.csv.gz"
    rec = read_record(path, ay="ay", roll_rate="wx", roll_angle="roll", speed="vf")
    assert rec.channels["yaw_rate"] == "wz" and rec.channels["ax"] == "ax"
    est = estimate_road(rec.t, rec.ay, rec.roll_rate, rec.speed, rec.yaw_rate, rec.ax)
    late = rec.t - rec.t[0] >= 5.0
    rms = lambda x: float(np.degrees(np.sqrt(np.mean((x - rec.roll_angle)[late] ** 2))))  # noqa
    base = complementary_baseline(rec.ay, rec.roll_rate, rec.speed, rec.yaw_rate, rec.dt)
    ours = rms(est.roll_horizontal)
    # measured today: 0005 0.12° (baseline 0.21°), 0019 0.08° (0.12°), 0030_0034 0.16° (0.59°)
    assert ours <= rms(base)
    assert ours < 0.25


@pytest.fixture(scope="module")
def high_imu():
    # an IMU 0.9 m above the ground sits ~0.8 m above the sedan's roll axis
    return simulate(sensor="ideal", fs=100, seed=1, duration=60.0, imu_position=(0, 0, 0.9))


def test_imu_height_gives_the_roll_axis_model(high_imu):
    from rollid.sim import load_vehicle
    from rollid.sim.vehicle import equivalent_linear

    veh = load_vehicle("midsize_sedan")
    axis, _ = equivalent_linear(veh, imu_height=veh.roll_axis_height)
    zs = high_imu.meta["z_s"]
    corrected = identify_record(high_imu.record, methods=("rls",), imu_height=zs)["rls"].model
    apparent = identify_record(high_imu.record, methods=("rls",))["rls"].model
    # measured today: corrected within 0.6 % of the roll-axis model; uncorrected +155 %
    for name in ("k1", "k2", "k"):
        assert getattr(corrected, name) == pytest.approx(getattr(axis, name), rel=0.02)
    assert apparent.k1 > 2 * axis.k1
    # the apparent model is the sensor's own equivalent (J_xs − m_s·h_r·z_s)
    assert apparent.k1 == pytest.approx(high_imu.equivalent.k1, rel=0.03)


def test_flipped_yaw_rate_is_named_a_convention_problem(high_imu):
    rec = high_imu.record.replace(yaw_rate=-high_imu.record.yaw_rate)
    res = identify_record(rec, methods=("rls",))
    assert res.road is None
    assert any("disagree in sign" in n and "convention" in n for n in res.notes)


def test_road_figures_are_one_set_of_numbers(shared_data, tmp_path, capsys):
    """The roll to the horizontal's error figures: the JSON, the CLI line and the report
    show the same rounded numbers (rollid.scores.road_scores, one definition)."""
    import json

    from rollid.cli import run
    from rollid.numfmt import fmt

    path = shared_data / "real" / "kitti_oxts" / "2011_09_26_drive_0019_oxts.csv.gz"
    code = run(["identify", str(path), "--ay", "ay", "--roll-rate", "wx", "--roll-angle",
                "roll", "--speed", "vf", "--reference-frame", "horizontal", "--method", "rls",
                "--json", str(tmp_path / "r.json"), "--report", str(tmp_path / "rep")])
    out = capsys.readouterr().out
    assert code == 0
    road = json.loads((tmp_path / "r.json").read_text())["results"][0]["road"]
    ef = road["roll_angle_abs_vs_reference"]
    assert road["reference_frame"] == "horizontal" and ef["rms_e_phi_deg"] < 0.25
    rms = fmt(ef["rms_e_phi_deg"], "rms_e_phi_deg")
    page = (tmp_path / "rep" / "index.html").read_text()
    assert f"RMS {rms} deg" in out.replace("\n", " ")
    assert f"RMS {rms} deg" in page and 'id="road"' in page


def test_bad_road_options_are_one_line_naming_the_file(tmp_path, cli, high_imu):
    prof = tmp_path / "prof.csv"
    prof.write_text("distance,bank\n0,1\n0,2\n")
    code, _, err = cli("simulate", "--bank-profile", prof, "--duration", "5", "--out",
                       tmp_path / "x.csv")
    assert code == 2 and err.strip().count("\n") == 0
    assert "prof.csv" in err and "distances must increase" in err
    drive = tmp_path / "d.csv"
    high_imu.write(drive)
    code, _, err = cli("identify", drive, "--imu-height", "5", "--method", "rls")
    # an option's mistake, refused before any file is read (as --skew): it names the option
    assert code == 2 and "--imu-height" in err and err.strip().count("\n") == 0
    assert not (tmp_path / "x.csv").exists()
