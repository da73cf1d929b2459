"""Vehicle physics checked against independent truths: symmetry, analytic steady states,
the linearised roll equation, eigenfrequency, and integration-step convergence."""

from __future__ import annotations

import numpy as np
import pytest

from rollid.model import G
from rollid.sim import equivalent_linear, list_vehicles, load_vehicle, simulate, static_roll_angle
from rollid.sim.run import ground_truth_fit

TRUE = ["ay_true", "ay_road_true", "roll_angle_true", "roll_rate_true", "yaw_rate_true",
        "roll_acc_true", "ay_cog_true", "sideslip_true"]


def test_straight_driving_stays_straight_and_level():
    run = simulate("suv", "straight", sensor="ideal", duration=10.0)
    tab = run.table
    for c in TRUE:
        assert np.max(np.abs(tab[c])) < 1e-12, c
    assert np.allclose(tab["speed_true"], 80 / 3.6, rtol=1e-9)
    # Wheel loads: the static split, left = right.
    assert np.allclose(tab["fz_fl_true"], tab["fz_fr_true"], rtol=1e-12)


def test_left_and_right_manoeuvres_are_mirror_images():
    left = simulate("compact_car", "step", ay_target=6.0, sensor="ideal").table
    right = simulate("compact_car", "step", ay_target=-6.0, sensor="ideal").table
    assert np.max(np.abs(left["roll_angle_true"])) > 0.03  # a real manoeuvre
    for c in TRUE:
        scale = np.max(np.abs(left[c]))
        assert np.max(np.abs(left[c] + right[c])) <= 1e-9 * scale, c
    for a, b in (("fz_fl_true", "fz_fr_true"), ("fz_rl_true", "fz_rr_true")):
        assert np.allclose(left[a], right[b], rtol=1e-10)
    assert np.allclose(left["speed_true"], right["speed_true"], rtol=1e-12)


@pytest.mark.parametrize("name", ["compact_car", "midsize_sedan", "suv"])
def test_steady_circle_roll_matches_the_analytic_roll_gradient(name):
    veh = load_vehicle(name)
    model, info = equivalent_linear(veh)
    run = simulate(veh, "circle", ay_target=2.0, sensor="ideal", duration=12.0)
    end = run.table.iloc[-100:]
    phi, aym = end["roll_angle_true"].mean(), end["ay_true"].mean()
    # Reached the target lateral acceleration (amplitude calibration).
    assert end["ay_cog_true"].mean() == pytest.approx(2.0, rel=0.005)
    # phi/a_y,m = m_s·h_r/c_e, with no gravity term in c_e (it is inside a_y,m).
    assert phi / aym == pytest.approx(info["ms_hr"] / info["c_e"], rel=0.02)
    assert phi / aym == pytest.approx(model.roll_gradient, rel=0.02)
    # Gravity in a_y,m: a_y,m - a_y·cosφ = g·sinφ (IMU at the CoG station, steady).
    assert aym - end["ay_cog_true"].mean() * np.cos(phi) == pytest.approx(G * np.sin(phi),
                                                                           rel=1e-3)


def test_steady_circle_at_high_ay_matches_the_nonlinear_static_solution():
    veh = load_vehicle("suv")
    run = simulate(veh, "circle", ay_target=6.5, sensor="ideal", duration=12.0)
    end = run.table.iloc[-100:]
    phi, aym = end["roll_angle_true"].mean(), end["ay_true"].mean()
    assert phi == pytest.approx(static_roll_angle(veh, aym), rel=1e-4)
    # ...which is no longer the linear one (progressive springs, bump stops).
    assert phi < 0.98 * equivalent_linear(veh)[0].roll_gradient * aym
    # Load transfer: the inner wheels unload, the total load stays m·g.
    total = end[["fz_fl_true", "fz_fr_true", "fz_rl_true", "fz_rr_true"]].sum(axis=1)
    assert np.allclose(total, veh.mass * G, rtol=2e-3)
    assert (end["fz_fr_true"] > end["fz_fl_true"]).all()


@pytest.mark.parametrize("name", ["compact_car", "midsize_sedan", "suv"])
def test_roll_eigenfrequency_in_a_step_response(name):
    # Non-parametric: the phase of Φ(jω)/A_y,m(jω) from the step response crosses -90° at the
    # undamped eigenfrequency of a second-order system.
    run = simulate(name, "step", ay_target=4.0, sensor="ideal", duration=12.0)
    d = run.internal
    dt = d["t"][1] - d["t"][0]
    n = 2 ** 18
    h = np.fft.rfft(np.diff(d["roll_angle_true"]), n) / np.fft.rfft(np.diff(d["ay_true"]), n)
    f = np.fft.rfftfreq(n, dt)
    band = (f > 0.3) & (f < 5.0)
    ph, fb = np.unwrap(np.angle(h[band])), f[band]
    i = int(np.flatnonzero((ph[:-1] > -np.pi / 2) & (ph[1:] <= -np.pi / 2))[0])
    f90 = np.interp(-np.pi / 2, [ph[i + 1], ph[i]], [fb[i + 1], fb[i]])
    assert f90 == pytest.approx(run.equivalent.natural_frequency_hz, rel=0.05)
    # The low-frequency gain is the roll gradient.
    assert abs(h[1]) == pytest.approx(run.equivalent.roll_gradient, rel=0.05)


def test_linearised_vehicle_obeys_the_paper_roll_equation_exactly():
    # Linear springs and dampers: J_xs·φ̈ + d_e·φ̇ + c_e·φ = m_s·h_r·a_y,m must hold to
    # integration accuracy although tyres, load transfer and yaw stay nonlinear.
    veh = load_vehicle("compact_car").with_(
        progression_f=0.0, progression_r=0.0, damper_digression_f=1.0,
        damper_digression_r=1.0, bump_stop_rate_f=0.0, bump_stop_rate_r=0.0)
    run = simulate(veh, "paper", ay_target=1.0, sensor="ideal", duration=60.0)
    d, m = run.internal, run.meta
    res = (m["J_xs"] * d["roll_acc_true"] + m["d_e"] * d["roll_rate_true"]
           + m["c_e"] * d["roll_angle_true"] - m["ms_hr"] * d["ay_true"])
    assert np.sqrt(np.mean(res ** 2)) < 1e-4 * np.sqrt(np.mean((m["ms_hr"] * d["ay_true"]) ** 2))


def test_equivalent_parameters_match_a_fit_on_ground_truth(paper_runs):
    for name, run in paper_runs.items():
        eq = run.equivalent
        fit = ground_truth_fit(run.internal, t_from=2.0)
        # At the paper's 4 m/s²: dampers pass their knee near the roll resonance and the
        # springs stiffen, so the best linear fit deviates a little from small-signal values.
        assert fit["k1"] == pytest.approx(eq.k1, rel=0.02), name
        assert fit["k2"] == pytest.approx(eq.k2, rel=0.03), name
        assert fit["k"] == pytest.approx(eq.k, rel=0.01), name
        assert run.meta["ground_truth_fit"]["k1"] == pytest.approx(fit["k1"], rel=0.01)
    for name in paper_runs:
        small = simulate(name, "paper", ay_target=1.0, sensor="ideal")
        fit, eq = small.meta["ground_truth_fit"], small.equivalent
        for key in ("k1", "k2", "k"):  # small amplitude: nearly linear (measured ≤ 0.11 %)
            assert fit[key] == pytest.approx(getattr(eq, key), rel=0.003), (name, key)


def test_halving_the_integration_step_changes_little():
    kw = dict(sensor="ideal", amplitude=0.5, duration=60.0)
    a = simulate("midsize_sedan", "paper", dt=1e-3, **kw).table
    b = simulate("midsize_sedan", "paper", dt=0.5e-3, **kw).table
    # Stated tolerance: 1e-4 of each signal's range (RK4, error ~h⁴; measured ~1e-5).
    for c in ("ay_true", "roll_angle_true", "roll_rate_true", "yaw_rate_true", "fz_fl_true"):
        scale = np.ptp(a[c])
        assert np.max(np.abs(a[c] - b[c])) < 1e-4 * scale, c


def test_speed_is_held_through_the_paper_drive(paper_runs):
    for run in paper_runs.values():
        v = run.table["speed_true"]
        assert np.max(np.abs(v - 80 / 3.6)) < 0.02 * 80 / 3.6


def test_bank_angle_rolls_the_body_and_enters_a_y_m_but_not_ay_road():
    beta = 0.05
    run = simulate("midsize_sedan", "straight", sensor="ideal", bank_angle=beta, duration=6.0)
    veh = run.meta
    first = run.table.iloc[0]
    # At rest on the bank: suspension balances the gravity moment, M(φ) = m_s·g·h_r·sin(φ+β).
    phi0 = first["roll_angle_true"]
    assert phi0 == pytest.approx(veh["ms_hr"] * G * np.sin(phi0 + beta) / veh["c_e"], rel=0.02)
    # The chassis accelerometer reads gravity along the rolled body axis; ay_road does not.
    t = run.table
    resid = t["ay_true"] - (t["ay_road_true"] * np.cos(t["roll_angle_true"])
                            + G * np.sin(t["roll_angle_true"] + beta))
    assert np.max(np.abs(resid.iloc[50:])) < 0.02  # only the small φ̈ lever terms remain
    flat = simulate("midsize_sedan", "straight", sensor="ideal", duration=6.0)
    assert abs(np.mean(t["ay_true"]) - np.mean(flat.table["ay_true"])) > 0.3


def test_wheel_loads_sum_to_weight_throughout(paper_runs):
    run = paper_runs["midsize_sedan"]
    veh = load_vehicle("midsize_sedan")
    total = run.table[["fz_fl_true", "fz_fr_true", "fz_rl_true", "fz_rr_true"]].sum(axis=1)
    assert np.allclose(total, veh.mass * G, rtol=2e-3)


def test_all_builtin_cars_run_every_manoeuvre_briefly():
    from rollid.sim import list_manoeuvres

    for veh in list_vehicles():
        for man in list_manoeuvres():
            run = simulate(veh, man, sensor="ideal", duration=3.0, fs=50.0)
            assert np.isfinite(run.table.to_numpy()).all(), (veh, man)
