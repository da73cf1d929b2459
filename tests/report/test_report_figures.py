"""The figures: what they draw, checked against the plant and the inputs, not against themselves."""

from __future__ import annotations

import math
import os
import pathlib
import re
import subprocess
import sys
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.figure import Figure
from report_helpers import TRUTH, make_identification

from rollid import G
from rollid.report import FIGURE_KEYS, figures
from rollid.report.figures import _thin

UNIT = re.compile(r"\[(deg|deg/s|m/s²|Hz|rad/s|1/s²|1/s|rad/m|deg/g|km/h|s|-)\]")


@pytest.fixture(scope="module")
def figs_ref(ident_ref):
    return figures(ident_ref, truth=TRUTH)


@pytest.fixture(scope="module")
def figs_noref(ident_noref):
    return figures(ident_noref)


def _line(ax, label: str):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert found, f"no line {label!r} in {[ln.get_label() for ln in ax.get_lines()]}"
    return found[0]


def test_keys_types_and_unit_labels(figs_ref, figs_noref) -> None:
    for figs in (figs_ref, figs_noref):
        assert tuple(figs) == FIGURE_KEYS
        for key, fig in figs.items():
            assert isinstance(fig, Figure), key
            for ax in fig.axes:
                if not ax.get_visible() or ax.get_label() == "<colorbar>":
                    continue
                if ax.get_ylabel():  # secondary axes carry only an x label
                    assert UNIT.search(ax.get_ylabel()), (key, ax.get_ylabel())
            xlabels = [ax.get_xlabel() for ax in fig.axes if ax.get_xlabel()]
            assert xlabels and all(UNIT.search(x) for x in xlabels), (key, xlabels)


def test_signals_show_the_record_in_display_units(ident_ref, figs_ref) -> None:
    rec = ident_ref.record
    axes = figs_ref["signals"].axes
    assert len(axes) == 5  # a_y, roll rate, roll angle, steer, speed
    want = [rec.ay, np.degrees(rec.roll_rate), np.degrees(rec.roll_angle),
            np.degrees(rec.steer), rec.speed * 3.6]
    for ax, y in zip(axes, want, strict=True):
        drawn = ax.get_lines()[0].get_ydata()
        # The min/max envelope keeps the extremes exactly.
        assert np.max(drawn) == pytest.approx(np.max(y)) and np.min(drawn) == pytest.approx(
            np.min(y))


def test_signals_without_optional_channels(ident_noref) -> None:
    from rollid import Identification, Record
    rec = ident_noref.record
    bare = Record(t=rec.t, ay=rec.ay, roll_rate=rec.roll_rate)
    fig = figures(Identification(bare, ident_noref.methods))["signals"]
    assert [ax.get_ylabel() for ax in fig.axes] == [r"$a_{y,m}$ [m/s²]",
                                                   r"$\dot\varphi$ [deg/s]"]


def test_parameters_draw_histories_settle_times_and_truth(ident_ref, figs_ref) -> None:
    axes = figs_ref["parameters"].axes
    for ax, name in zip(axes, ("k1", "k2", "k"), strict=True):
        assert _line(ax, "true value").get_ydata()[0] == pytest.approx(getattr(TRUTH, name))
        rls = _line(ax, "RLS (method 1)").get_ydata()
        final = getattr(ident_ref["rls"].model, name)
        assert rls[-1] == pytest.approx(final)
        lo, hi = ax.get_ylim()
        # Scaled to show truth and final values, not the start-up transient.
        assert lo < min(final, getattr(TRUTH, name)) and hi > max(final, getattr(TRUTH, name))
        assert hi - lo < 2 * abs(final)
        vlines = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_linestyle() == ":"]
        assert ident_ref["rls"].settle[name] in vlines


def test_error_figures_are_reference_minus_estimate(ident_ref, figs_ref) -> None:
    rec = ident_ref.record
    ax = figs_ref["roll_angle_error"].axes[0]
    for key, label in (("rls", "RLS (method 1)"), ("smo", "observer (method 2)")):
        r = ident_ref[key]
        e = np.degrees(rec.roll_angle - r.roll_angle)
        drawn = _line(ax, label).get_ydata()
        assert np.nanmax(drawn) == pytest.approx(np.max(e))
        assert np.nanmin(drawn) == pytest.approx(np.min(e))
        ed = np.degrees(rec.roll_rate - r.roll_rate)
        drawn_d = _line(figs_ref["roll_rate_error"].axes[0], label).get_ydata()
        assert np.nanmax(np.abs(drawn_d)) == pytest.approx(np.max(np.abs(ed)))
    # The y range is the settled part's, so the paper-sized errors are readable.
    r = ident_ref["rls"]
    settled = np.degrees(rec.roll_angle - r.roll_angle)[r.t >= r.error_start()]
    lo, hi = ax.get_ylim()
    assert hi >= np.max(np.abs(settled)) and hi < 3 * np.max(np.abs(settled))


def test_settle_argument_moves_the_shaded_start(ident_ref) -> None:
    fig = figures(ident_ref, settle=50.0)["roll_angle_error"]
    ax = fig.axes[0]
    spans = [p for p in ax.patches if "before the error window" in p.get_label()]
    assert len(spans) == 1
    span = spans[0]
    assert span.get_x() == pytest.approx(0.0)
    assert span.get_x() + span.get_width() == pytest.approx(50.0)


def test_no_reference_says_so(ident_noref, figs_noref) -> None:
    ax = figs_noref["roll_angle_error"].axes[0]
    texts = " ".join(t.get_text() for t in ax.texts)
    assert "No reference roll angle" in texts
    # It shows the estimates instead, unchanged.
    r = ident_noref["smo"]
    drawn = _line(ax, r"$\hat\varphi$, observer (method 2)").get_ydata()
    assert np.nanmax(drawn) == pytest.approx(np.degrees(np.max(r.roll_angle)))
    # The roll-rate error still exists: measured minus estimate.
    assert figs_noref["roll_rate_error"].axes[0].get_lines()
    assert "measured" in figs_noref["roll_rate_error"]._suptitle.get_text()


def test_bode_models_truth_and_data(ident_ref, figs_ref) -> None:
    ax_g, ax_p, ax_c = figs_ref["bode"].axes[:3]
    for label, model in (("true model", TRUTH), ("RLS (method 1)", ident_ref["rls"].model),
                         ("observer (method 2)", ident_ref["smo"].model)):
        ln = _line(ax_g, label)
        f = ln.get_xdata()
        h = model.k / ((2j * np.pi * f) ** 2 + model.k2 * 2j * np.pi * f + model.k1)
        np.testing.assert_allclose(ln.get_ydata(), np.degrees(np.abs(h)) * G, rtol=1e-9)
    data = _line(ax_g, r"data: H1 of $\varphi / a_{y,m}$")
    f, g = data.get_xdata(), data.get_ydata()
    sel = (f > 0.1) & (f < 4)
    np.testing.assert_allclose(g[sel], TRUTH.gain_deg_per_g(f[sel]), rtol=0.05)
    ph = _line(ax_p, "true model")
    f = ph.get_xdata()
    h = TRUTH.k / ((2j * np.pi * f) ** 2 + TRUTH.k2 * 2j * np.pi * f + TRUTH.k1)
    np.testing.assert_allclose(ph.get_ydata(), np.degrees(np.unwrap(np.angle(h))), atol=1e-9)
    assert ph.get_ydata()[0] > -5 and ph.get_ydata()[-1] < -170  # 0 → −180° low-pass
    coh = ax_c.get_lines()[0].get_ydata()
    assert np.all((coh >= 0) & (coh <= 1)) and np.median(coh) > 0.95
    lo, hi = ax_g.get_ylim()
    assert lo < TRUTH.gain_deg_per_g(10.0) and hi > TRUTH.gain_deg_per_g(TRUTH.natural_frequency_hz)


def test_bode_without_reference_uses_the_roll_rate_pair(figs_noref) -> None:
    ax_g = figs_noref["bode"].axes[0]
    labels = [ln.get_label() for ln in ax_g.get_lines()]
    assert r"data: H1 of $\dot\varphi / \dot a_{y,m}$" in labels
    assert "true model" not in labels


def test_invalid_method_has_no_model_curve() -> None:
    ident = make_identification(reference=True, rls_valid=False, duration=30.0)
    figs = figures(ident)
    labels = [ln.get_label() for ln in figs["bode"].axes[0].get_lines()]
    assert "RLS (method 1)" not in labels and "observer (method 2)" in labels
    # Its online estimate is not a result: left out of the error figures, with a note ...
    for key in ("roll_angle_error", "roll_rate_error"):
        ax = figs[key].axes[0]
        drawn = [ln.get_label() for ln in ax.get_lines()]
        assert "RLS (method 1)" not in drawn and "observer (method 2)" in drawn
        assert "Left out: RLS (method 1)" in " ".join(t.get_text() for t in ax.texts)
    # ... and its parameter histories are drawn as what they are.
    drawn = [ln.get_label() for ln in figs["parameters"].axes[0].get_lines()]
    assert "RLS (method 1): not valid, not used" in drawn


def test_roll_angle_figure_shows_the_used_angle_over_the_reference(ident_ref, figs_ref) -> None:
    rec = ident_ref.record
    top, bottom = figs_ref["roll_angle"].axes[:2]
    ref = _line(top, "reference roll angle φ").get_ydata()
    assert np.max(ref) == pytest.approx(np.degrees(np.max(rec.roll_angle)))
    used = [ln for ln in top.get_lines() if ln.get_label().startswith(r"$\hat\varphi$, RLS")]
    assert len(used) == 1
    want = np.degrees(ident_ref["rls"].roll_angle_final)
    assert np.max(used[0].get_ydata()) == pytest.approx(np.max(want))
    err = np.degrees(rec.roll_angle - ident_ref["rls"].roll_angle_final)
    assert np.max(bottom.get_lines()[0].get_ydata()) == pytest.approx(np.max(err))


def test_time_axis_is_the_whole_record_in_plain_seconds() -> None:
    # A logger's clock: the record starts at t = 46408.58 s and the RLS history is defined
    # only on a few seconds of it.
    from rollid import Identification, Record
    base = make_identification(reference=True, duration=20.0)
    rec = base.record
    t = rec.t + 46408.58
    shifted = Record(t=t, ay=rec.ay, roll_rate=rec.roll_rate, roll_angle=rec.roll_angle,
                     source="late.csv")
    methods = {}
    for key, r in base.methods.items():
        k1 = r.k1.copy()
        k1[(rec.t < 6.3) | (rec.t > 7.85)] = np.nan
        methods[key] = type(r)(**{**{f: getattr(r, f) for f in r.__dataclass_fields__},
                                  "t": t, "k1": k1,
                                  "settle": {n: v + 46408.58 for n, v in r.settle.items()}})
    figs = figures(Identification(shifted, methods))
    for key in ("signals", "parameters", "roll_angle", "roll_angle_error"):
        fig = figs[key]
        fig.canvas.draw()
        ax = fig.axes[-1] if key != "roll_angle_error" else fig.axes[0]
        lo, hi = ax.get_xlim()
        assert lo == pytest.approx(0.0) and hi == pytest.approx(rec.t[-1] - rec.t[0]), key
        assert ax.xaxis.get_offset_text().get_text() == "", key
        assert "from the record start" in ax.get_xlabel() and "46408.580" in ax.get_xlabel()


def test_figures_from_threads_agree() -> None:
    # Built without pyplot, two threads must neither crash nor see each other's artists.
    idents = [make_identification(reference=True, duration=20.0),
              make_identification(reference=False, duration=20.0)]
    out: dict[int, dict] = {}
    errors: list[BaseException] = []

    def work(i: int) -> None:
        try:
            out[i] = figures(idents[i], truth=TRUTH if i == 0 else None)
        except BaseException as exc:  # noqa: BLE001 - reported by the main thread
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert len(out[0]["signals"].axes) == 5 and len(out[1]["signals"].axes) == 4
    assert "true model" in [ln.get_label() for ln in out[0]["bode"].axes[0].get_lines()]


def test_no_pyplot_and_headless() -> None:
    code = ("import sys; sys.path.insert(0, 'tests/report');"
            "from report_helpers import make_identification;"
            "from rollid.report import figures;"
            "figs = figures(make_identification(duration=10.0));"
            "[f.savefig(__import__('io').BytesIO(), format='png') for f in figs.values()];"
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'")
    # No display and no backend preference: must still work (a CI box, a Dask worker).
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MPLBACKEND")}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=str(pathlib.Path(__file__).parents[2]), env=env, timeout=120)
    assert res.returncode == 0, res.stderr


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 30_000), max_points=st.integers(10, 5000), seed=st.integers(0, 9),
       nan_frac=st.floats(0, 0.5))
def test_thin_keeps_extremes_order_and_bound(n: int, max_points: int, seed: int,
                                             nan_frac: float) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    y = rng.standard_normal(n).cumsum()
    y[rng.random(n) < nan_frac] = np.nan
    tt, yy = _thin(t, y, max_points)
    assert tt.size <= max(n, 0) and (n <= max_points or tt.size <= max_points + 2 * math.ceil(
        2 * n / max_points))
    assert np.all(np.diff(tt) >= 0)
    if np.isfinite(y).any():
        assert np.nanmax(yy) == np.nanmax(y) and np.nanmin(yy) == np.nanmin(y)
    # Every drawn point is a real sample at its real time.
    fin = np.isfinite(yy)
    idx = np.rint(tt[fin] / 0.01).astype(int)
    np.testing.assert_array_equal(y[idx], yy[fin])
