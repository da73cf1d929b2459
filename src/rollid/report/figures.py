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
from ..result import Identification, MethodResult
from .frf import COHERENCE_OK, FrequencyResponseEstimate, estimate_frf

__all__ = ["FIGURE_KEYS", "figures", "method_label", "error_start"]

#: The figures :func:`figures` returns, in the paper's order (Figs. 4-8).
FIGURE_KEYS = ("signals", "parameters", "roll_rate_error", "roll_angle_error", "bode")

#: Most points drawn per line.  Long 1 kHz records are thinned by a min/max envelope so
#: peaks (what an error plot is read for) survive while PNG size and draw time stay bounded.
MAX_POINTS = 6000

_METHOD_NAMES = {"rls": "RLS (method 1)", "smo": "observer (method 2)"}
_METHOD_COLORS = {"rls": "tab:blue", "smo": "tab:orange"}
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
    """Time [s] from which errors are judged: ``settle`` if given, else the method's settle time.

    A method that never settles is judged over the whole record.
    """
    if settle is not None:
        return float(settle)
    ts = result.settle_time
    return float(result.t[0]) if math.isnan(ts) else float(ts)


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
    for ax, (y, ylabel, name) in zip(axes, rows, strict=True):
        _plot(ax, rec.t, y, color="black", linewidth=0.8, label=name)
        ax.set_ylabel(ylabel)
        # A title, not a legend: any legend corner hides part of a ramp or a sweep.
        ax.set_title(name, loc="left", fontsize=9, pad=3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Measured signals — {rec.source}")
    return fig


# -- Fig. 5: parameter convergence ----------------------------------------------------------

def parameters_figure(ident: Identification, truth: RollModel | None = None) -> Figure:
    """k1, k2 and k of every method against time, with settle times and the true values."""
    colors = _colors(ident)
    specs = (("k1", r"$k_1$ [1/s²]"), ("k2", r"$k_2$ [1/s]"), ("k", r"$k$ [rad/m]"))
    fig, axes = _new_figure(3)
    for ax, (name, ylabel) in zip(axes, specs, strict=True):
        hists, anchors = [], []
        for key, r in ident.methods.items():
            h = np.asarray(getattr(r, name), float)
            _plot(ax, r.t, h, color=colors[key], label=method_label(key, r))
            hists.append(h[h.size // 10:])  # judge the range on what follows start-up
            if r.model is not None:
                anchors.append(getattr(r.model, name))
            ts = r.settle.get(name, math.nan)
            if math.isfinite(ts):
                ax.axvline(ts, color=colors[key], linestyle=":", linewidth=1.0)
        if truth is not None:
            ax.axhline(getattr(truth, name), label="true value", **_TRUTH_STYLE)
            anchors.append(getattr(truth, name))
        lim = _robust_limits(hists, anchors)
        if lim is not None:
            # At least ±5 % around the values: a perfect identification should read as a flat
            # line on the value, not as noise blown up to fill the axis.
            mid = 0.5 * (lim[0] + lim[1])
            half = max(0.5 * (lim[1] - lim[0]), 0.05 * max(abs(a) for a in anchors or [mid]))
            ax.set_ylim(mid - half, mid + half)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_ylabel(ylabel)
    _legend_below(axes[0])
    axes[-1].set_xlabel("time [s]   (dotted: settle time, within ±2 % of the final value)")
    fig.suptitle("Parameter convergence")
    return fig


# -- Figs. 6 and 7: errors ------------------------------------------------------------------

def _error_axes(ax, ident: Identification, series: dict[str, np.ndarray], settle: float | None,
                ylabel: str) -> None:
    """Draw one error series per method; scale to the settled part and shade start-up."""
    colors = _colors(ident)
    settled, t_max = [], None
    for key, e in series.items():
        r = ident.methods[key]
        _plot(ax, r.t, e, color=colors[key], label=method_label(key, r))
        t0 = error_start(r, settle)
        settled.append(e[r.t >= t0])
        t_max = t0 if t_max is None else max(t_max, t0)
    t = ident.record.t
    if t_max is not None and t_max > t[0]:
        ax.axvspan(t[0], t_max, color="0.85", alpha=0.6, linewidth=0,
                   label="settling (axis scaled to the part after it)")
    lim = _robust_limits(settled, [0.0], lo_q=0.0, hi_q=100.0, pad=0.15)
    if lim is not None:
        m = max(abs(lim[0]), abs(lim[1]))
        ax.set_ylim(-m, m)
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("time [s]")
    _legend_below(ax)


def _legend_below(ax) -> None:
    """One legend row under the axes: inside, any corner hides part of a sweep."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.figure.legend(handles, labels, loc="outside lower center", ncols=len(handles),
                         fontsize=8, frameon=False)


def _message(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=11,
            wrap=True, bbox=dict(boxstyle="round", facecolor="lightyellow", edgecolor="0.6"))


def roll_rate_error_figure(ident: Identification, settle: float | None = None) -> Figure:
    """e_φ̇ = φ̇ − φ̂̇: measured roll rate minus each method's online estimate."""
    rec = ident.record
    series = {key: np.degrees(rec.roll_rate - r.roll_rate) for key, r in ident.methods.items()
              if np.isfinite(r.roll_rate).any()}
    fig, (ax,) = _new_figure(1, 3.6)
    if series:
        _error_axes(ax, ident, series, settle, r"$e_{\dot\varphi}=\dot\varphi-\hat{\dot\varphi}$"
                    " [deg/s]")
    else:
        _message(ax, "No method produced a roll-rate estimate.")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("[deg/s]")
    ref = "reference" if rec.roll_angle is not None else "measured"
    fig.suptitle(f"Roll-rate error ({ref} roll rate minus estimate)")
    return fig


def roll_angle_error_figure(ident: Identification, settle: float | None = None) -> Figure:
    """e_φ = φ − φ̂ when a reference roll angle exists; otherwise the estimates φ̂ and a note."""
    rec = ident.record
    colors = _colors(ident)
    fig, (ax,) = _new_figure(1, 3.6)
    if rec.roll_angle is not None:
        series = {key: np.degrees(rec.roll_angle - r.roll_angle)
                  for key, r in ident.methods.items() if np.isfinite(r.roll_angle).any()}
        if series:
            _error_axes(ax, ident, series, settle, r"$e_\varphi=\varphi-\hat\varphi$ [deg]")
        else:
            _message(ax, "No method produced a roll-angle estimate.")
        fig.suptitle("Roll-angle error (reference minus estimate)")
        return fig
    # Without a reference the error cannot be formed; the estimate itself is still worth
    # seeing, and the note keeps anyone from mistaking it for an error plot.
    for key, r in ident.methods.items():
        if np.isfinite(r.roll_angle).any():
            _plot(ax, r.t, np.degrees(r.roll_angle), color=colors[key],
                  label=rf"$\hat\varphi$, {method_label(key, r)}")
    ax.set_ylabel(r"$\hat\varphi$ [deg]")
    ax.set_xlabel("time [s]")
    _legend_below(ax)
    ax.text(0.01, 0.97, "No reference roll angle in this record: the error φ − φ̂ cannot be "
            "computed.\nShown instead: each method's online roll-angle estimate φ̂.",
            transform=ax.transAxes, ha="left", va="top", fontsize=9,
            bbox=dict(boxstyle="round", facecolor="lightyellow", edgecolor="0.6"))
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
        "parameters": parameters_figure(identification, truth),
        "roll_rate_error": roll_rate_error_figure(identification, settle),
        "roll_angle_error": roll_angle_error_figure(identification, settle),
        "bode": bode_figure(identification, truth, frf),
    }
