"""Steering programmes: shapes, amplitudes, frequencies, user series, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollid import InputError
from rollid.sim import MANOEUVRES, from_series, list_manoeuvres, simulate
from rollid.sim.manoeuvres import STEER_RATE, get_manoeuvre

T = np.arange(0, 100.0 + 1e-9, 1e-3)
RNG = np.random.default_rng(0)


def test_all_required_manoeuvres_exist():
    need = {"paper", "step", "sine", "random", "single_sine", "pseudo_random", "circle",
            "ramp_steer", "straight"}
    assert need <= set(list_manoeuvres())
    stds = {m.standard for m in MANOEUVRES.values()}
    assert {"ISO 7401", "ISO 8725", "ISO 8726", "ISO 4138"} <= stds


def test_paper_drive_ramp_steps_sweep():
    amp = 0.4
    sw = MANOEUVRES["paper"].steering(T, amp, RNG)
    assert sw[T < 2.0].max() == 0.0
    assert sw[np.searchsorted(T, 12.0)] == pytest.approx(amp)  # end of the ramp
    assert np.all(np.diff(sw[(T > 2.0) & (T < 12.0)]) > 0)  # a ramp
    assert np.max(np.abs(np.diff(sw))) <= STEER_RATE * 1e-3 * 1.0001 + 2 * math.pi * 4 * amp * 1e-3
    mid = np.searchsorted(T, 21.25 + 2.5 * np.arange(8))  # middle of each plateau
    assert np.allclose(sw[mid] / amp, [1, 0, -1, 0, 0.5, 0, -0.5, 0], atol=1e-12)
    # Sweep 0.1 -> 4 Hz: zero crossings give the instantaneous frequency at both ends.
    sweep_t, sweep = T[T >= 40.0], sw[T >= 40.0]
    zc = sweep_t[np.flatnonzero(np.diff(np.sign(sweep)) != 0)]
    f_start = 1 / (2 * (zc[1] - zc[0]))
    f_end = 1 / (2 * (zc[-1] - zc[-2]))
    assert f_start == pytest.approx(0.1, rel=0.15)
    assert f_end == pytest.approx(4.0, rel=0.05)
    assert np.max(np.abs(sweep)) == pytest.approx(amp, rel=1e-3)


def test_sine_frequency_and_single_period():
    sw = MANOEUVRES["sine"].steering(T[:20001], 1.0, RNG, freq_hz=0.8)
    spec = np.abs(np.fft.rfft(sw[1000:]))
    f = np.fft.rfftfreq(sw[1000:].size, 1e-3)
    assert f[np.argmax(spec)] == pytest.approx(0.8, abs=0.06)
    one = MANOEUVRES["single_sine"].steering(T[:6001], 1.0, RNG)
    nz = T[:6001][one != 0]
    assert nz[-1] - nz[0] == pytest.approx(2.0, abs=2e-3)  # one period of 0.5 Hz
    assert np.sum(one) * 1e-3 == pytest.approx(0.0, abs=1e-6)


def test_pseudo_random_is_binary_and_random_is_band_limited():
    sw = MANOEUVRES["pseudo_random"].steering(T[:60001], 0.3, RNG)
    plateau = sw[(T[:60001] > 1.2)]
    share = np.mean(np.isclose(np.abs(plateau), 0.3))
    assert share > 0.85
    assert abs(np.mean(plateau)) < 0.05  # a maximal-length sequence is balanced
    rnd = MANOEUVRES["random"].steering(T[:60001], 0.3, np.random.default_rng(1))
    assert np.std(rnd[5000:]) == pytest.approx(0.15, rel=0.1)
    spec = np.abs(np.fft.rfft(rnd)) ** 2
    f = np.fft.rfftfreq(rnd.size, 1e-3)
    assert spec[f > 4.0].sum() < 0.01 * spec.sum()


def test_step_rate_and_target_acceleration():
    run = simulate("midsize_sedan", "step", ay_target=4.0, sensor="ideal", duration=6.0)
    sw = run.table["steer_true"].to_numpy()
    amp = run.meta["steering_amplitude_rad"]
    assert sw[-1] == pytest.approx(amp)
    assert np.max(np.diff(sw)) <= STEER_RATE / 100 * 1.0001
    # Steady state of a step steer = the target (amplitude found on the nonlinear car).
    assert run.table["ay_cog_true"].iloc[-50:].mean() == pytest.approx(4.0, rel=0.01)


def test_ramp_steer_reaches_the_target_at_the_end():
    run = simulate("compact_car", "ramp_steer", ay_target=5.0, sensor="ideal", duration=40.0)
    ay = run.table["ay_cog_true"].to_numpy()
    assert np.all(np.diff(ay[200:]) > -1e-4)  # quasi-static, monotone
    assert ay[-1] == pytest.approx(5.0, rel=0.02)
    assert run.meta["quasi_static"] is True


def test_user_series_is_interpolated_and_used_as_given():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    s = np.array([0.0, 0.0, 0.2, 0.2])
    run = simulate("suv", {"t": t, "steer": s}, sensor="ideal", fs=100.0)
    assert run.record.duration == pytest.approx(4.0)
    assert run.table["steer_true"].iloc[150] == pytest.approx(0.1)
    assert run.meta["manoeuvre"] == "user" and run.meta["steering_amplitude_rad"] is None
    same = simulate("suv", np.column_stack([t, s]), sensor="ideal", fs=100.0)
    assert same.table.equals(run.table)


def test_manoeuvre_errors():
    with pytest.raises(InputError, match="unknown manoeuvre 'slalom'"):
        get_manoeuvre("slalom")
    with pytest.raises(InputError, match="not strictly increasing"):
        from_series([0, 2, 1], [0, 0, 0])
    with pytest.raises(InputError, match="is it in degrees"):
        from_series([0, 1, 2], [0, 90, 0])
    with pytest.raises(InputError, match="bad option"):
        simulate("suv", "sine", duration=2.0, manoeuvre_options={"frequency": 2.0})
