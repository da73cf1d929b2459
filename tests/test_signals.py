"""The analysis view's decimation (rollid.signals.decimate): filter, alignment, streaming."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import scipy.signal

from rollid.model import RollModel
from rollid.signals import antialias_taps, decimate, decimation_factor


@pytest.mark.parametrize("q", [2, 5, 10, 16])
def test_antialias_filter_is_flat_in_the_pass_band_and_80_db_down_from_nyquist(q):
    h = antialias_taps(q)
    assert h.size % 2 == 1 and np.allclose(h, h[::-1]) and math.isclose(h.sum(), 1.0)
    f, resp = scipy.signal.freqz(h, worN=16384, fs=1.0)
    mag = np.abs(resp)
    assert np.max(np.abs(mag[f <= 0.2 / q] - 1.0)) < 3e-4
    assert 20 * np.log10(mag[f >= 0.5 / q].max()) < -78.0


def test_decimation_factor():
    assert decimation_factor(1000.0, 100.0) == 10
    assert decimation_factor(250.0, 100.0) == 2
    assert decimation_factor(100.0, 100.0) == 1
    assert decimation_factor(50.0, 100.0) == 1


@pytest.mark.parametrize("q", [1, 3, 10])
def test_decimate_is_zero_phase_and_keeps_every_qth_sample(q):
    fs = 1000.0
    t = np.arange(20001) / fs
    x = np.sin(2 * math.pi * 2.0 * t) + 0.3 * np.cos(2 * math.pi * 7.0 * t)
    y, _ = decimate(x, q)
    assert y.size == math.ceil(t.size / q)
    inner = slice(50, -50)
    # a 2 Hz and 7 Hz signal passes unchanged and undelayed (pass band, zero phase)
    assert np.max(np.abs(y - x[::q])[inner]) < 5e-4


def test_decimate_removes_what_would_alias():
    fs, q = 1000.0, 10
    t = np.arange(50001) / fs
    # 93 Hz would alias to 7 Hz at 100 Hz
    y, _ = decimate(np.sin(2 * math.pi * 93.0 * t), q)
    assert np.max(np.abs(y[100:-100])) < 2e-4


def test_same_filter_on_input_and_output_keeps_the_lti_relation():
    # a roll model's output decimated is the model driven by the decimated input
    fs, q = 1000.0, 10
    rng = np.random.default_rng(3)
    b, a = scipy.signal.butter(2, [0.2, 3.0], "bandpass", fs=fs)
    u = scipy.signal.lfilter(b, a, rng.standard_normal(60001))
    m = RollModel(120.0, 9.0, 1.2)
    _, rate = m.simulate(u, 1.0 / fs)
    ud, _ = decimate(u, q)
    yd, _ = decimate(rate, q)
    _, rate_d = m.simulate(ud, q / fs)
    s = slice(200, -200)
    # what is left is the first-order hold's interpolation error at 100 Hz (~0.2 %), not
    # the filter: the decimation itself commutes with the model
    assert np.sqrt(np.mean((rate_d - yd)[s] ** 2)) < 5e-3 * np.std(yd)


@pytest.mark.parametrize("q", [1, 2, 7, 10])
def test_streaming_chunks_equal_one_call(q):
    rng = np.random.default_rng(q)
    for _ in range(8):
        x = rng.standard_normal(int(rng.integers(1, 5000)))
        whole, _ = decimate(x, q)
        cuts = np.r_[0, np.sort(rng.integers(0, x.size + 1, size=int(rng.integers(0, 9)))),
                     x.size]
        zi, out = None, []
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            y, zi = decimate(x[a:b], q, zi, final=False)
            out.append(y)
            zi = pickle.loads(pickle.dumps(zi))       # a state survives a process boundary
        y, _ = decimate(None, q, zi, final=True)
        out.append(y)
        got = np.concatenate(out)
        assert got.size == whole.size
        # the same products summed in the same order: bit for bit
        np.testing.assert_array_equal(got, whole)


@pytest.mark.parametrize("q", [3, 10])
def test_chunks_read_in_two_parts_equal_one_call(q):
    # a chunk after the first is read as (buffered tail, chunk) without joining them:
    # chunks shorter and longer than the filter, cuts at every phase of q, the last
    # chunk final itself (as the analysis view feeds them)
    rng = np.random.default_rng(10 + q)
    x = np.cumsum(rng.standard_normal(700))
    half = antialias_taps(q).size // 2
    whole, _ = decimate(x, q)
    for first in (0, 1, q - 1, q, q + 1, 2 * q):
        for size in (1, q - 1, q + 1, 2 * half + q - 1, 2 * half + q + 1, 397):
            cuts = list(range(first, x.size, size)) if first else list(range(size, x.size,
                                                                             size))
            edges = [0, *cuts, x.size]
            zi, out = None, []
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                y, zi = decimate(x[a:b], q, zi, final=b == x.size)
                out.append(y)
            np.testing.assert_array_equal(np.concatenate(out), whole)


def test_taps_are_designed_once_and_handed_out_as_copies():
    # decimate reads one read-only design per factor; callers get their own copy
    h = antialias_taps(10)
    h[:] = 0.0
    again = antialias_taps(10)
    assert again.flags.writeable and again.sum() == pytest.approx(1.0, abs=1e-15)
    x = np.sin(np.arange(5000) * 0.01)
    np.testing.assert_array_equal(decimate(x, 10)[0], decimate(x.copy(), 10)[0])
    with pytest.raises(ValueError, match="q must be"):
        antialias_taps(0)


def test_state_of_another_factor_is_refused():
    _, zf = decimate(np.ones(100), 5, final=False)
    with pytest.raises(ValueError, match="not a state"):
        decimate(np.ones(10), 10, zf)


def test_a_short_record_gives_its_held_value():
    y, _ = decimate(np.array([3.0, 3.0]), 10)
    np.testing.assert_allclose(y, [3.0])


def test_butter_designs_are_scipy_s_and_fresh_copies():
    import scipy.signal

    from rollid.signals import butter

    for order, wn, btype, fs in [(2, 3.0, "lowpass", 100.0), (4, (0.2, 5.0), "bandpass", 1e3),
                                 (2, 0.1, "highpass", 200.0)]:
        want = scipy.signal.butter(order, list(wn) if isinstance(wn, tuple) else wn, btype,
                                   fs=fs, output="sos")
        a, b = butter(order, wn, btype, fs=fs), butter(order, wn, btype, fs=fs)
        np.testing.assert_array_equal(a, want)
        a[0, 0] = 123.0                        # a caller's copy: the next one is intact
        np.testing.assert_array_equal(butter(order, wn, btype, fs=fs), want)
        assert b is not a
    bb, aa = butter(2, 5.0, fs=100.0, output="ba")
    wb, wa = scipy.signal.butter(2, 5.0, fs=100.0)
    np.testing.assert_array_equal(bb, wb)
    np.testing.assert_array_equal(aa, wa)
    with pytest.raises(ValueError):
        butter(2, 5.0, fs=100.0, output="zpk")
