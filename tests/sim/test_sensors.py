"""Sensor models do what they say: noise, bias, quantisation, band limit, latency, skew,
sample rate; jitter and dropouts only in the raw table."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from rollid import InputError
from rollid.sim import SENSOR_PRESETS, ChannelSensor, SensorModel, simulate
from rollid.sim.sensors import apply_channel

DT = 1e-3


def _rng(seed: int = 1) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_noise_level_and_bias_on_a_long_run():
    n = 400_001
    x = np.sin(np.arange(n) * DT)  # any truth; the error is what counts
    spec = ChannelSensor(noise=0.02, bias=0.05)
    y = apply_channel(x, DT, 10, spec, _rng())
    err = y - x[::10]
    # 40 001 samples: the std of the sample std is ~0.35 %, of the mean ~0.5 % of sigma.
    assert np.std(err) == pytest.approx(0.02, rel=0.02)
    assert np.mean(err) == pytest.approx(0.05, abs=4 * 0.02 / math.sqrt(err.size))
    # White: neighbouring samples uncorrelated.
    e = err - err.mean()
    assert abs(np.dot(e[1:], e[:-1]) / np.dot(e, e)) < 0.03


def test_quantisation_step():
    x = np.linspace(-3, 3, 100_001)
    q = 0.01
    y = apply_channel(x, DT, 1, ChannelSensor(resolution=q, bias=0.0123), _rng())
    k = y / q
    assert np.allclose(k, np.round(k), atol=1e-6)
    assert np.max(np.abs(y - (x + 0.0123))) <= q / 2 + 1e-12
    # Error uniform in ±q/2: RMS q/√12.
    assert np.std(y - x - 0.0123) == pytest.approx(q / math.sqrt(12), rel=0.03)


def test_scale_error():
    x = np.linspace(0, 2, 1001)
    y = apply_channel(x, DT, 1, ChannelSensor(scale_error=0.01), _rng())
    assert np.allclose(y, 1.01 * x)


def test_latency_is_a_pure_delay():
    t = np.arange(20_001) * DT
    x = np.sin(2 * np.pi * 1.3 * t) + 0.3 * np.sin(2 * np.pi * 4.1 * t)
    y = apply_channel(x, DT, 5, ChannelSensor(latency=0.0123), _rng())
    ts = t[::5]
    expect = np.interp(ts - 0.0123, t, x)
    assert np.max(np.abs(y - expect)) < 1e-12
    # Compared with the analytic delayed signal: linear-interpolation error only.
    exact = np.sin(2 * np.pi * 1.3 * (ts - 0.0123)) + 0.3 * np.sin(2 * np.pi * 4.1 * (ts - 0.0123))
    assert np.max(np.abs(y[20:] - exact[20:])) < 1e-4


def test_band_limit_is_minus_3_db_at_the_cut_off():
    fc = 20.0
    t = np.arange(40_001) * DT
    gains = []
    for f in (2.0, fc, 80.0):
        x = np.sin(2 * np.pi * f * t)
        y = apply_channel(x, DT, 1, ChannelSensor(bandwidth=fc, filter_order=2), _rng())
        gains.append(np.std(y[10_000:]) / np.std(x[10_000:]))
    assert gains[0] == pytest.approx(1.0, abs=0.01)
    assert gains[1] == pytest.approx(1 / math.sqrt(2), rel=0.01)
    # Digital Butterworth (bilinear, prewarped): |H|² = 1/(1 + (tan(πf/fs)/tan(πfc/fs))^2N).
    ratio = math.tan(math.pi * 80.0 * DT) / math.tan(math.pi * fc * DT)
    assert gains[2] == pytest.approx(1 / math.sqrt(1 + ratio ** 4), rel=0.01)
    # A constant passes unchanged from the first sample (filter starts in steady state).
    y = apply_channel(np.full(1000, 3.0), DT, 1, ChannelSensor(bandwidth=fc), _rng())
    assert np.allclose(y, 3.0)


def test_band_limit_near_internal_nyquist_is_refused():
    with pytest.raises(InputError, match=r"'ay\.bandwidth'"):
        apply_channel(np.zeros(100), DT, 1, ChannelSensor(bandwidth=480.0), _rng(), name="ay")


def test_sample_rate_and_channel_skew_in_a_simulation():
    sensor = SensorModel(name="skewed", skew=0.015)
    run = simulate("midsize_sedan", "sine", sensor=sensor, fs=200.0, duration=6.0)
    t = run.table["t"].to_numpy()
    assert np.allclose(np.diff(t), 1 / 200.0, rtol=0, atol=1e-12)
    assert run.record.fs == pytest.approx(200.0)
    d = run.internal
    # The roll rate is the truth delayed by 15 ms; a_y,m is not delayed.
    expect = np.interp(t - 0.015, d["t"], d["roll_rate_true"])
    assert np.max(np.abs(run.table["roll_rate"] - expect)) < 1e-12
    assert np.array_equal(run.table["ay"], run.table["ay_true"])


def test_presets_on_a_long_straight_drive():
    run = simulate("suv", "straight", sensor="mems", duration=300.0, seed=3)
    tab = run.table
    spec = SENSOR_PRESETS["mems"].roll_rate
    err = tab["roll_rate"] - tab["roll_rate_true"]
    # Noise + bias + quantisation (variance q²/12 adds to the noise variance).
    assert np.mean(err) == pytest.approx(spec.bias, abs=5e-5)
    assert np.std(err) == pytest.approx(math.hypot(spec.noise, spec.resolution / math.sqrt(12)),
                                        rel=0.03)
    ay = SENSOR_PRESETS["mems"].ay
    assert np.allclose(tab["ay"] / ay.resolution, np.round(tab["ay"] / ay.resolution), atol=1e-6)
    assert np.std(tab["ay"] - tab["ay_true"]) == pytest.approx(
        math.hypot(ay.noise, ay.resolution / math.sqrt(12)), rel=0.03)
    # The reference roll angle of the MEMS preset is ground truth.
    assert np.array_equal(tab["roll_angle"], tab["roll_angle_true"])


def test_ideal_sensor_is_the_truth_and_seeds_repeat():
    run = simulate("compact_car", "single_sine", sensor="ideal")
    for ch in ("ay", "roll_rate", "roll_angle", "yaw_rate", "speed", "steer", "ay_road"):
        assert np.array_equal(run.table[ch], run.table[ch + "_true"]), ch
    a = simulate("compact_car", "single_sine", sensor="ins", seed=5).table
    b = simulate("compact_car", "single_sine", sensor="ins", seed=5).table
    c = simulate("compact_car", "single_sine", sensor="ins", seed=6).table
    assert a.equals(b) and not a["ay"].equals(c["ay"])


def test_raw_table_jitter_and_dropouts_leave_the_record_uniform():
    run = simulate("midsize_sedan", "sine", sensor="ideal", duration=100.0)
    raw = run.raw_table(jitter=0.001, dropout=0.02, burst=3, seed=1)
    assert len(raw) == pytest.approx(0.98 * len(run.table), rel=0.01)
    stamp_err = raw["t"] - raw["t_true"]
    assert np.std(stamp_err) == pytest.approx(0.001, rel=0.05)
    assert np.max(np.abs(stamp_err)) <= 0.45 / 100 + 1e-12
    assert np.all(np.diff(raw["t"]) > 0)
    # Values are those of the true instants.
    full = run.table.set_index("t")
    assert np.array_equal(raw["ay"], full.loc[raw["t_true"], "ay"])
    assert np.allclose(np.diff(run.record.t), 0.01)


def test_invalid_sensor_settings_are_refused():
    with pytest.raises(InputError, match=r"'roll_rate\.noise'"):
        simulate("suv", "straight", duration=1.0,
                 sensor=SENSOR_PRESETS["mems"].with_channel("roll_rate", noise=-1.0))
    with pytest.raises(InputError, match="unknown sensor preset 'cheap'"):
        simulate("suv", "straight", duration=1.0, sensor="cheap")
    with pytest.raises(InputError, match="unknown sensor channel"):
        SENSOR_PRESETS["mems"].with_channel("pitch_rate", noise=1.0)
    run = simulate("suv", "straight", duration=2.0)
    with pytest.raises(InputError, match="dropout"):
        run.raw_table(dropout=1.5)


def test_latency_and_filter_lag_show_in_cross_correlation():
    # End-to-end through the MEMS preset: a_y,m lags its truth by latency + filter delay.
    run = simulate("midsize_sedan", "random", sensor="mems", fs=1000.0, duration=60.0, seed=2)
    spec = SENSOR_PRESETS["mems"].ay
    sos = scipy.signal.butter(spec.filter_order, spec.bandwidth, fs=1000.0, output="sos")
    w, h = scipy.signal.sosfreqz(sos, worN=[0.5], fs=1000.0)
    group = -np.angle(h[0]) / (2 * np.pi * 0.5)  # low-frequency group delay of the filter
    x = run.table["ay_true"].to_numpy() - run.table["ay_true"].mean()
    y = run.table["ay"].to_numpy() - run.table["ay"].mean()
    lags = np.arange(0, 60)
    xc = [np.dot(x[: x.size - k], y[k:]) for k in lags]
    assert lags[int(np.argmax(xc))] / 1000.0 == pytest.approx(spec.latency + group, abs=0.0015)
