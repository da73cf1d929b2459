"""The data's own frequency response (Welch H1) against a plant with a known RollModel."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from report_helpers import TRUTH, make_identification

from rollid import Record, RollModel
from rollid.report import estimate_frf


def smooth_drive(model: RollModel, fs: float, duration: float, f_max: float, seed: int = 1,
                 oversample: int = 20) -> Record:
    """Band-limited random a_y,m, simulated on a fine grid and sampled at ``fs``.

    Simulating finely and then sampling keeps the hold assumption of the simulation
    out of the sampled signals, so they are samples of the continuous solution.
    """
    rng = np.random.default_rng(seed)
    fine = fs * oversample
    n = int(duration * fine)
    sos = scipy.signal.butter(8, f_max, fs=fine, output="sos")
    ay = scipy.signal.sosfiltfilt(sos, rng.standard_normal(n)) * 8.0
    phi, phid = model.simulate(ay, 1.0 / fine)
    sl = slice(0, None, oversample)
    t = np.arange(ay[sl].size) / fs
    return Record(t=t, ay=ay[sl], roll_rate=phid[sl], roll_angle=phi[sl], source="smooth")


@pytest.mark.parametrize("use_reference", [True, False])
def test_h1_matches_the_plant_on_the_paper_like_drive(use_reference: bool) -> None:
    rec = make_identification(reference=True).record
    est = estimate_frf(rec, use_reference=use_reference)
    assert est.kind == ("roll_angle/ay" if use_reference else "roll_rate/d(ay)/dt")
    band = (est.f >= 0.1) & (est.f <= 4.0)
    good = band & (est.coherence > 0.95)
    # The drive excites the whole band: most of it must be usable, not a lucky few points.
    assert good.sum() > 0.9 * band.sum()
    ratio = est.h[good] / TRUTH.frequency_response(est.f[good])
    # A chirp through finite Hann windows is not stationary: a few bins leak by ~3 %.
    gain_err = np.abs(np.abs(ratio) - 1)
    assert np.median(gain_err) < 0.01 and np.max(gain_err) < 0.05
    phase_err = np.abs(np.degrees(np.angle(ratio)))
    assert np.median(phase_err) < 0.5 and np.max(phase_err) < 6.0


def test_derivative_pair_is_corrected_for_the_central_difference() -> None:
    # At 20 Hz sampling a 6 Hz component sits where sin(ωT)/(ωT) ≈ 0.5: an
    # uncorrected central difference would double the estimated gain there.
    model = RollModel(600.0, 20.0, 3.0)   # f_n ≈ 3.9 Hz, inside the excited band
    rec = smooth_drive(model, fs=20.0, duration=400.0, f_max=7.0)
    est = estimate_frf(rec, use_reference=False, nperseg=256)
    sel = (est.f > 0.2) & (est.f < 6.0) & (est.coherence > 0.99)
    assert sel.sum() > 50
    ratio = est.h[sel] / model.frequency_response(est.f[sel])
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.02
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 2.0
    # ... and the test has teeth: uncorrected, these bins would be more than 50 % off.
    hi = est.f[sel] > 5.0
    assert hi.sum() > 5
    assert np.all(np.abs(ratio[hi] / np.sinc(2 * est.f[sel][hi] / rec.fs)) > 1.5)


def test_coherence_follows_the_output_noise() -> None:
    # White input and white output noise: γ² = |G|²σu² / (|G|²σu² + σn²) per frequency.
    rng = np.random.default_rng(3)
    fs, n = 100.0, 2**16
    u = rng.standard_normal(n)
    phi, phid = TRUTH.simulate(u, 1 / fs)
    # Output noise chosen to put γ² ≈ 0.5 near 2 Hz where |G| peaks, lower above.
    g2 = np.abs(TRUTH.frequency_response(2.0)) ** 2
    sigma_n = float(np.sqrt(g2))  # psd_n = σn²/fs·2 = psd_u·|G|² at 2 Hz
    noisy = phi + sigma_n * rng.standard_normal(n)
    rec = Record(t=np.arange(n) / fs, ay=u, roll_rate=phid, roll_angle=noisy)
    est = estimate_frf(rec, nperseg=512)
    expect = (np.abs(TRUTH.frequency_response(est.f)) ** 2
              / (np.abs(TRUTH.frequency_response(est.f)) ** 2 + sigma_n**2))
    sel = (est.f > 0.5) & (est.f < 15)
    assert np.max(np.abs(est.coherence[sel] - expect[sel])) < 0.12
    assert np.mean(np.abs(est.coherence[sel] - expect[sel])) < 0.03


def test_compare_separates_the_true_model_from_a_wrong_one() -> None:
    est = estimate_frf(make_identification(reference=True).record)
    right = est.compare(TRUTH.frequency_response(est.f))
    wrong = est.compare(TRUTH.with_(k1=240.0).frequency_response(est.f))
    assert right["n_points"] > 50
    assert right["median_gain_err_pct"] < 1.0 and right["median_phase_err_deg"] < 0.5
    assert wrong["median_gain_err_pct"] > 5.0
    none = est.compare(TRUTH.frequency_response(est.f), threshold=1.01)
    assert none["n_points"] == 0 and np.isnan(none["median_gain_err_pct"])


def test_reference_is_required_when_asked_for() -> None:
    rec = make_identification(reference=False).record
    with pytest.raises(ValueError, match="no reference roll angle"):
        estimate_frf(rec, use_reference=True)
    assert estimate_frf(rec).kind == "roll_rate/d(ay)/dt"


@settings(max_examples=25, deadline=None)
@given(k1=st.floats(50.0, 900.0), zeta=st.floats(0.2, 1.5), k=st.floats(0.3, 5.0))
def test_h1_recovers_arbitrary_plants(k1: float, zeta: float, k: float) -> None:
    model = RollModel(k1, 2 * zeta * np.sqrt(k1), k)
    rng = np.random.default_rng(0)
    fs, n = 100.0, 2**15
    u = rng.standard_normal(n)
    phi, phid = model.simulate(u, 1 / fs)
    # 20 s windows resolve the narrowest resonance drawn here (half-power width 0.45 Hz)
    # with ~9 bins; coarser windows bias the peak, which is Welch's limit, not a bug.
    est = estimate_frf(Record(t=np.arange(n) / fs, ay=u, roll_rate=phid, roll_angle=phi),
                       nperseg=2048)
    # White input, FOH simulation: below fs/20 the sampled response is G within ~1 %.
    sel = (est.f > 0.3) & (est.f < 5.0)
    ratio = est.h[sel] / model.frequency_response(est.f[sel])
    assert np.all(est.coherence[sel] > 0.95)
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.04
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 3.0
