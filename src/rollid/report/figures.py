"""Matplotlib figures like the paper's Figs. 4-8, built without pyplot.

Every figure is a fresh :class:`matplotlib.figure.Figure` with its own Agg
canvas: no global pyplot state, so figures can be built from several threads
(a Dask worker, a web server) and on a machine without a display.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..model import G, RollModel
from ..result import SETTLE_BAND, Identification, MethodResult
from .frf import COHERENCE_OK, FrequencyResponseEstimate, estimate_frf

__all__ = ["FIGURE_KEYS", "figures", "method_label", "error_start"]

#: The figures :func:`figures` returns, in the paper's order (Figs. 4-8).
#: "roll_angle" (the roll angle each method finally gives, over the reference) is rollid's own.
FIGURE_KEYS = ("signals", "roll_angle", "parameters", "roll_rate_error", "roll_angle_error",
               "bode")

#: Most points drawn per line.  Long 1 kHz records are thinned by a min/max envelope so
#: peaks (what an error plot is read for) survive while PNG size and draw time stay bounded.
MAX_POINTS = 6000

_METHOD_NAMES = {"rls": "RLS (method 1)", "smo": "observer (method 2)",
                 "oe": "output error (method 3)"}
_METHOD_COLORS = {"rls": "tab:blue", "smo": "tab:orange", "oe": "tab:green"}
_OTHER_COLORS = ("tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
_TRUTH_STYLE = dict(color="black", linestyle="--", linewidth=1.2)


def method_label(key: str, result: MethodResult) -> str:
    """Human name of a method entry: "RLS (method 1)", plus the key/config when not plain."""
    base = _METHOD_NAMES.get(result.method, result.method)
    if key != result.method:
        return f"{base} [{key}]"
    if result.config not in ("", "default"):
        return f"{base} [{result.config}]"
    return base


def _colors(ident: Identification) -> dict[str, str]:
    """A stable colour per method key: RLS blue and observer orange in every figure."""
    out: dict[str, str] = {}
    used: set[str] = set()
    others = iter(_OTHER_COLORS)
    for key, r in ident.methods.items():
        c = _METHOD_COLORS.get(r.method)
        if c is None or c in used:
            c = next(others, "tab:gray")
        used.add(c)
        out[key] = c
    return out


def _new_figure(nrows: int, height_per_row: float = 2.3) -> tuple[Figure, list]:
    fig = Figure(figsize=(10.0, 1.2 + height_per_row * nrows), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.35)
    return fig, list(axes)


def _thin(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    """At most ~``max_points`` samples of (t, y), keeping each bucket's min and max."""
    n = y.size
    if n <= max_points:
        return t, y
    per = int(math.ceil(2 * n / max_points))
    m = n // per
    tb = t[: m * per].reshape(m, per)
    yb = y[: m * per].reshape(m, per)
    finite = np.isfinite(yb)
    lo = np.argmin(np.where(finite, yb, np.inf), axis=1)
    hi = np.argmax(np.where(finite, yb, -np.inf), axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    rows = np.arange(m)
    idx = np.stack([first, second], axis=1)
    t_out = tb[rows[:, None], idx].ravel()
    y_out = yb[rows[:, None], idx].ravel()
    # A bucket with no finite sample stays a gap in the line.
    y_out[np.repeat(~finite.any(axis=1), 2)] = np.nan
    return (np.concatenate([t_out, t[m * per:]]), np.concatenate([y_out, y[m * per:]]))


def _plot(ax, t, y, **kw) -> None:
    tt, yy = _thin(np.asarray(t, float), np.asarray(y, float))
    ax.plot(tt, yy, linewidth=kw.pop("linewidth", 1.0), **kw)


def _robust_limits(values: Iterable[np.ndarray], anchors: Iterable[float] = (),
                   lo_q: float = 1.0, hi_q: float = 99.0, pad: float = 0.12,
                   ) -> tuple[float, float] | None:
    """Y limits that show the bulk of the data and every anchor, ignoring rare spikes.

    Identifier start-up transients run to many times the final value; autoscaling
    to them flattens the converged part, which is what the plot is read for.
    """
    parts = [np.asarray(v, float).ravel() for v in values]
    data = np.concatenate(parts) if parts else np.empty(0)
    data = data[np.isfinite(data)]
    anc = [a for a in anchors if a is not None and math.isfinite(a)]
    if data.size == 0 and not anc:
        return None
    pts = list(anc)
    if data.size:
        pts += [float(np.percentile(data, lo_q)), float(np.percentile(data, hi_q))]
    lo, hi = min(pts), max(pts)
    span = hi - lo
    if span <= 0:
        span = abs(hi) if hi != 0 else 1.0
    return lo - pad * span, hi + pad * span


def error_start(result: MethodResult, settle: float | None) -> float:
    """Where the online estimate's errors are judged from [s, record time]:
    :meth:`MethodResult.error_start`, the definition the tables use too."""
    return result.error_start(settle)


def _time(ident: Identification, t: np.ndarray) -> np.ndarray:
    """Plain seconds from the record's start: a drive logged at t = 46408 s reads 0-60 s,
    not as ticks with a "+4.641e4" offset."""
    return np.asarray(t, float) - float(ident.record.t[0])


def _time_axis(ax, ident: Identification, extra: str = "") -> None:
    """The whole record on the x axis, in plain seconds from its start, said so."""
    t = ident.record.t
    ax.set_xlim(0.0, float(t[-1] - t[0]))
    ax.ticklabel_format(axis="x", useOffset=False, style="plain")
    start = "" if abs(t[0]) < 1e-9 else f"; the record starts at t = {t[0]:.3f} s"
    ax.set_xlabel(f"time from the record start [s]{start}{extra}")


def _usable_online(r: MethodResult) -> bool:
    """Whether a method's online estimate belongs to a valid dynamic model."""
    return bool(r.valid) and np.isfinite(r.roll_angle).any()


# -- Fig. 4: measured signals ---------------------------------------------------------------

def signals_figure(ident: Identification) -> Figure:
    """a_y,m, roll rate and, when present, reference roll angle, steering angle and speed."""
    rec = ident.record
    rows: list[tuple[np.ndarray, str, str]] = [
        (rec.ay, r"$a_{y,m}$ [m/s²]", "lateral acceleration (chassis-fixed sensor)"
         if rec.ay_frame == "body" else "lateral acceleration (road frame)"),
        (np.degrees(rec.roll_rate), r"$\dot\varphi$ [deg/s]", "roll rate"),
    ]
    if rec.roll_angle is not None:
        rows.append((np.degrees(rec.roll_angle), r"$\varphi$ [deg]", "roll angle (reference)"))
    if rec.steer is not None:
        rows.append((np.degrees(rec.steer), r"$\delta_H$ [deg]", "steering-wheel angle"))
    if rec.speed is not None:
        rows.append((rec.speed * 3.6, r"$v_x$ [km/h]", "speed"))
    fig, axes = _new_figure(len(rows), 1.8)
    tr = _time(ident, rec.t)
    for ax, (y, ylabel, name) in zip(axes, rows, strict=True):
        _plot(ax, tr, y, color="black", linewidth=0.8, label=name)
        ax.set_ylabel(ylabel)
        # A title, not a legend: any legend corner hides part of a ramp or a sweep.
        ax.set_title(name, loc="left", fontsize=9, pad=3)
    _time_axis(axes[-1], ident)
    # The path is the file's, not ours: a "$" in it must not start matplotlib's math text.
    fig.suptitle(f"Measured signals — {rec.source}", parse_math=False, usetex=False)
    return fig


# -- Fig. 5: parameter convergence ----------------------------------------------------------

def parameters_figure(ident: Identification, truth: RollModel | None = None) -> Figure:
    """k1, k2 and k of every method against time, with settle times and the true values.

    The whole record is on the time axis; a method without a valid model is drawn thin,
    dashed and labelled so, and does not set the axis range.
    """
    colors = _colors(ident)
    specs = (("k1", r"$k_1$ [1/s²]"), ("k2", r"$k_2$ [1/s]"), ("k", r"$k$ [rad/m]"))
    fig, axes = _new_figure(3)
    any_valid = any(r.valid for r in ident.methods.values())
    for ax, (name, ylabel) in zip(axes, specs, strict=True):
        hists, anchors = [], []
        for key, r in ident.methods.items():
            h = np.asarray(getattr(r, name), float)
            tr = _time(ident, r.t)
            if r.valid:
                _plot(ax, tr, h, color=colors[key], label=method_label(key, r))
            else:
                _plot(ax, tr, h, color=colors[key], linestyle="--", linewidth=0.7, alpha=0.5,
                      label=f"{method_label(key, r)}: not valid, not used")
            if r.valid or not any_valid:
                hists.append(h[h.size // 10:])  # judge the range on what follows start-up
            if r.model is not None:
                anchors.append(getattr(r.model, name))
            ts = r.settle.get(name, math.nan)
            if math.isfinite(ts) and r.valid:
                ax.axvline(ts - ident.record.t[0], color=colors[key], linestyle=":",
                           linewidth=1.0)
        if truth is not None:
            ax.axhline(getattr(truth, name), label="true value", **_TRUTH_STYLE)
            anchors.append(getattr(truth, name))
        lim = _robust_limits(hists, anchors)
        if lim is not None:
            # At least ±5 % around the values: a perfect identification should read as a flat
            # line on the value, not as noise blown up to fill the axis.
            mid = 0.5 * (lim[0] + lim[1])
            half = max(0.5 * (lim[1] - lim[0]), 0.05 * max(abs(a) for a in anchors or [mid]),
                       1e-12)
            ax.set_ylim(mid - half, mid + half)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_ylabel(ylabel)
    if not any_valid:
        _note(axes[0], "No method gives a valid dynamic model: these histories are not "
              "results.")
    _legend_below(axes[0])
    _time_axis(axes[-1], ident, f"\n(dotted: from there on within ±{100 * SETTLE_BAND:g} % "
               "of the final value)")
    fig.suptitle("Parameter convergence")
    return fig


# -- the roll angle used ---------------------------------------------------------------------

def _used_series(ident: Identification) -> list[tuple[str, str, np.ndarray]]:
    """(label, colour, φ̂ [rad]) of each distinct roll angle the methods finally give.

    Methods that give the same series (both on the gradient fusion) share one line.
    """
    from ..scores import used_roll_angle

    colors = _colors(ident)
    out: list[tuple[str, str, np.ndarray]] = []
    for key, r in ident.methods.items():
        used = used_roll_angle(r)
        if used.series is None:
            continue
        phi = np.asarray(r.roll_angle_final, float)
        label = f"{method_label(key, r)}: {used.description}"
        for i, (lab, col, other) in enumerate(out):
            if other.shape == phi.shape and np.array_equal(other, phi, equal_nan=True):
                out[i] = (f"{lab}; {method_label(key, r)}: the same", col, other)
                break
        else:
            out.append((label, colors[key], phi))
    return out


def roll_angle_figure(ident: Identification) -> Figure:
    """The roll angle each method finally gives (dynamic model, or gradient fused with the
    roll rate) over the reference roll angle, and its error."""
    rec = ident.record
    series = _used_series(ident)
    has_ref = rec.roll_angle is not None
    fig, axes = _new_figure(2 if has_ref and series else 1, 2.8)
    ax = axes[0]
    tr = _time(ident, rec.t)
    if has_ref:
        _plot(ax, tr, np.degrees(rec.roll_angle), color="black", linewidth=1.4,
              label="reference roll angle φ")
    for label, col, phi in series:
        _plot(ax, tr, np.degrees(phi), color=col, linewidth=1.0, label=rf"$\hat\varphi$, {label}")
    ax.set_ylabel(r"roll angle [deg]")
    if not series:
        _message(ax, "No roll angle: the record identifies neither a dynamic model nor the "
                 "roll gradient (see the verdict).")
    if has_ref and series:
        ex = axes[1]
        for _label, col, phi in series:
            _plot(ex, tr, np.degrees(rec.roll_angle - phi), color=col, linewidth=0.9)
        ex.axhline(0.0, color="0.3", linewidth=0.6)
        ex.set_ylabel(r"$e_\varphi=\varphi-\hat\varphi$ [deg]")
        lim = _robust_limits([np.degrees(rec.roll_angle - p) for _, _, p in series], [0.0],
                             lo_q=0.0, hi_q=100.0, pad=0.15)
        if lim is not None:
            m = max(abs(lim[0]), abs(lim[1]))
            ex.set_ylim(-m, m)
    elif not has_ref and series:
        _note(ax, "No reference roll angle in this record: only the estimate is shown.")
    _legend_below(axes[0], ncols=1)
    _time_axis(axes[-1], ident)
    fig.suptitle("Roll angle used" + (" over the reference, and its error" if has_ref else ""))
    return fig


# -- Figs. 6 and 7: errors ------------------------------------------------------------------

def _error_axes(ax, ident: Identification, series: dict[str, np.ndarray], settle: float | None,
                ylabel: str) -> None:
    """Draw one error series per method; scale to the settled part and shade start-up."""
    colors = _colors(ident)
    settled, t_max = [], None
    t0 = float(ident.record.t[0])
    for key, e in series.items():
        r = ident.methods[key]
        _plot(ax, _time(ident, r.t), e, color=colors[key], label=method_label(key, r))
        start = error_start(r, settle)
        settled.append(e[r.t >= start])
        t_max = start if t_max is None else max(t_max, start)
    if t_max is not None and t_max > t0:
        ax.axvspan(0.0, t_max - t0, color="0.85", alpha=0.6, linewidth=0,
                   label="before the error window (axis scaled to the part after it)")
    lim = _robust_limits(settled, [0.0], lo_q=0.0, hi_q=100.0, pad=0.15)
    if lim is not None:
        m = max(abs(lim[0]), abs(lim[1]))
        ax.set_ylim(-m, m)
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    ax.set_ylabel(ylabel)
    _time_axis(ax, ident)
    _legend_below(ax)


def _legend_below(ax, ncols: int | None = None) -> None:
    """The legend under the axes: inside, any corner hides part of a sweep."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.figure.legend(handles, labels, loc="outside lower center",
                         ncols=ncols or len(handles), fontsize=8, frameon=False)


def _message(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=11,
            wrap=True, bbox=dict(boxstyle="round", facecolor="lightyellow", edgecolor="0.6"))


def _note(ax, text: str) -> None:
    ax.text(0.01, 0.97, text, transform=ax.transAxes, ha="left", va="top", fontsize=9,
            wrap=True, bbox=dict(boxstyle="round", facecolor="lightyellow", edgecolor="0.6"))


def _left_out(ident: Identification) -> str:
    """One line naming the methods whose online estimate is not drawn, and why."""
    out = [method_label(k, r) for k, r in ident.methods.items() if not _usable_online(r)]
    if not out:
        return ""
    return (f"Left out: {', '.join(out)} — no valid dynamic model,\nso the online estimate "
            "is not a result (the roll angle used is in the roll-angle figure).")


def roll_rate_error_figure(ident: Identification, settle: float | None = None) -> Figure:
    """e_φ̇ = φ̇ − φ̂̇: measured roll rate minus each valid method's online estimate."""
    rec = ident.record
    series = {key: np.degrees(rec.roll_rate - r.roll_rate) for key, r in ident.methods.items()
              if _usable_online(r) and np.isfinite(r.roll_rate).any()}
    fig, (ax,) = _new_figure(1, 3.6)
    if series:
        _error_axes(ax, ident, series, settle, r"$e_{\dot\varphi}=\dot\varphi-\hat{\dot\varphi}$"
                    " [deg/s]")
        if _left_out(ident):
            _note(ax, _left_out(ident))
    else:
        _message(ax, "No valid online roll-rate estimate to compare.\n" + _left_out(ident))
        _time_axis(ax, ident)
        ax.set_ylabel("[deg/s]")
    ref = "reference" if rec.roll_angle is not None else "measured"
    fig.suptitle(f"Roll-rate error ({ref} roll rate minus online estimate)")
    return fig


def roll_angle_error_figure(ident: Identification, settle: float | None = None) -> Figure:
    """e_φ = φ − φ̂ of the valid online estimates when a reference roll angle exists;
    otherwise those estimates φ̂ and a note."""
    rec = ident.record
    colors = _colors(ident)
    fig, (ax,) = _new_figure(1, 3.6)
    if rec.roll_angle is not None:
        series = {key: np.degrees(rec.roll_angle - r.roll_angle)
                  for key, r in ident.methods.items() if _usable_online(r)}
        if series:
            _error_axes(ax, ident, series, settle, r"$e_\varphi=\varphi-\hat\varphi$ [deg]")
            if _left_out(ident):
                _note(ax, _left_out(ident))
        else:
            _message(ax, "No valid online roll-angle estimate to compare.\n"
                     + _left_out(ident))
            _time_axis(ax, ident)
        fig.suptitle("Roll-angle error of the online estimates (reference minus estimate)")
        return fig
    # Without a reference the error cannot be formed; the estimate itself is still worth
    # seeing, and the note keeps anyone from mistaking it for an error plot.
    drawn = False
    for key, r in ident.methods.items():
        if _usable_online(r):
            _plot(ax, _time(ident, r.t), np.degrees(r.roll_angle), color=colors[key],
                  label=rf"$\hat\varphi$, {method_label(key, r)}")
            drawn = True
    ax.set_ylabel(r"$\hat\varphi$ [deg]")
    _time_axis(ax, ident)
    _legend_below(ax)
    text = ("No reference roll angle in this record: the error φ − φ̂ cannot be computed.\n"
            + ("Shown instead: each valid method's online roll-angle estimate φ̂."
               if drawn else "No valid online estimate either."))
    if _left_out(ident):
        text += "\n" + _left_out(ident)
    _note(ax, text)
    fig.suptitle("Roll-angle error: no reference roll angle")
    return fig


# -- Fig. 8: Bode plot ----------------------------------------------------------------------

def bode_figure(ident: Identification, truth: RollModel | None = None,
                frf: FrequencyResponseEstimate | None = None) -> Figure:
    """Gain [deg/g] and phase [deg] of each identified model against the data's H1 estimate."""
    rec = ident.record
    if frf is None:
        frf = estimate_frf(rec)
    colors = _colors(ident)
    f_lo = max(frf.resolution / 2, 0.01)
    f_hi = min(0.45 * rec.fs, 20.0)
    fm = np.geomspace(f_lo, f_hi, 600)
    fig = Figure(figsize=(10.0, 8.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax_g, ax_p, ax_c = fig.subplots(3, 1, sharex=True, height_ratios=[3, 3, 1.4])
    for ax in (ax_g, ax_p, ax_c):
        ax.grid(True, which="both", alpha=0.3)
    to_deg_per_g = math.degrees(1.0) * G

    sel = (frf.f >= f_lo) & (frf.f <= f_hi)
    f_e, h_e, c_e = frf.f[sel], frf.h[sel], frf.coherence[sel]
    good = c_e >= COHERENCE_OK
    ph_e = np.degrees(np.angle(h_e))
    ph_e = np.where(ph_e > 90.0, ph_e - 360.0, ph_e)  # a 2nd-order low-pass lags 0..180°
    gain_e = np.abs(h_e) * to_deg_per_g
    ax_g.loglog(f_e[~good], gain_e[~good], ".", color="0.75", markersize=3,
                label=f"data, coherence < {COHERENCE_OK}")
    ax_g.loglog(f_e[good], gain_e[good], ".", color="black", markersize=4, label=frf.label)
    ax_p.semilogx(f_e[~good], ph_e[~good], ".", color="0.75", markersize=3)
    ax_p.semilogx(f_e[good], ph_e[good], ".", color="black", markersize=4)
    ax_c.semilogx(f_e, c_e, color="black", linewidth=0.9)
    ax_c.axhline(COHERENCE_OK, color="0.5", linestyle=":", linewidth=0.8)

    gains = [gain_e[good]]
    curves: list[tuple[str, RollModel, dict]] = []
    for key, r in ident.methods.items():
        if r.model is not None:
            curves.append((method_label(key, r), r.model,
                           dict(color=colors[key], linewidth=1.6 if r.valid else 1.0,
                                linestyle="-" if r.valid else "-.")))
    if truth is not None:
        curves.append(("true model", truth, dict(_TRUTH_STYLE)))
    for label, model, style in curves:
        g, p = model.gain_phase(fm)
        ax_g.loglog(fm, g * to_deg_per_g, label=label, **style)
        ax_p.semilogx(fm, p, label=label, **style)  # labelled for lookup; no legend here
        gains.append(g * to_deg_per_g)
    lim = _robust_limits([np.log10(x[x > 0]) for x in gains], lo_q=0.0, hi_q=100.0, pad=0.08)
    if lim is not None:
        ax_g.set_ylim(10 ** lim[0], 10 ** lim[1])
    ax_p.set_ylim(-200, 20)
    ax_p.set_yticks(np.arange(-180, 1, 45))
    ax_c.set_ylim(0, 1.05)
    ax_c.set_xlim(f_lo, f_hi)
    ax_g.set_ylabel(r"gain $|\varphi/a_{y,m}|$ [deg/g]")
    ax_p.set_ylabel("phase [deg]")
    ax_c.set_ylabel(r"coherence $\gamma^2$ [-]")
    ax_c.set_xlabel("frequency [Hz]")
    top = ax_g.secondary_xaxis("top", functions=(lambda f: 2 * np.pi * f,
                                                 lambda w: w / (2 * np.pi)))
    top.set_xlabel("angular frequency [rad/s]")
    ax_g.legend(loc="lower left", fontsize=8)
    if not curves:
        _message(ax_p, "No method identified a model.")
    fig.suptitle(r"Bode plot of $G_\varphi(s)=k/(s^2+k_2 s+k_1)$: models vs data "
                 f"(Welch, {frf.nperseg} samples/segment, Δf = {frf.resolution:.3g} Hz)")
    return fig


def figures(
    identification: Identification, *, settle: float | None = None,
    truth: RollModel | None = None, frf: FrequencyResponseEstimate | None = None,
) -> dict[str, Figure]:
    """The report's figures, keyed as :data:`FIGURE_KEYS` (the paper's Figs. 4-8).

    ``settle`` [s] is the time from which errors are judged (default: each method's own
    settle time); ``truth`` is the true model of a simulated drive, drawn as a dashed line;
    ``frf`` an already computed data estimate for the Bode plot (default: :func:`estimate_frf`).
    """
    return {
        "signals": signals_figure(identification),
        "roll_angle": roll_angle_figure(identification),
        "parameters": parameters_figure(identification, truth),
        "roll_rate_error": roll_rate_error_figure(identification, settle),
        "roll_angle_error": roll_angle_error_figure(identification, settle),
        "bode": bode_figure(identification, truth, frf),
    }
