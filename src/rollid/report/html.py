"""The HTML report: one self-contained page with the tables and the figures.

Self-contained means readable offline and mailable as one file: the style sheet is
inlined and every figure is embedded as a ``data:image/png;base64`` URI; the page
references no external URL.  The PNGs are also written beside it for slides.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import math
import pathlib
from collections.abc import Mapping
from importlib import resources
from typing import Any

import numpy as np

from ..model import RollModel
from ..result import ErrorFigures, Identification, MethodResult
from .figures import FIGURE_KEYS, error_start, figures, method_label
from .frf import COHERENCE_OK, FrequencyResponseEstimate, estimate_frf

__all__ = ["PAPER_FIGURES", "render_html", "write_report"]

#: The paper's reported errors after settling (Tafner et al. 2012, §6), for ``reference_figures``.
PAPER_FIGURES: dict[str, dict[str, float]] = {
    "rls": {"max_abs_e_phi_deg": 0.08, "max_abs_e_phi_pct": 4.0, "max_abs_e_phidot_deg_s": 0.99},
    "smo": {"max_abs_e_phi_deg": 0.04, "max_abs_e_phi_pct": 2.0, "max_abs_e_phidot_deg_s": 0.42},
}

_CAPTIONS = {
    "signals": "Measured signals (cf. the paper's Fig. 4).",
    "parameters": "Convergence of the identified parameters (cf. Fig. 5).",
    "roll_rate_error": "Roll-rate error e<sub>φ̇</sub> = φ̇ − φ̂̇ of the online estimates "
                       "(cf. Fig. 6).",
    "roll_angle_error": "Roll-angle error e<sub>φ</sub> = φ − φ̂ of the online estimates "
                        "(cf. Fig. 7).",
    "bode": "Bode plot of the identified models against the frequency response estimated from "
            "the data (cf. Fig. 8). Black points: coherence ≥ {coh}; grey: below.",
}

_REFERENCE_LABEL = "reference"


def _fmt(x: Any, digits: int = 4) -> str:
    """A number to ``digits`` significant figures; nan/None as an em dash."""
    if x is None:
        return "—"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return html.escape(str(x))
    if not math.isfinite(xf):
        return "—"
    return f"{xf:.{digits}g}"


def _e(s: Any) -> str:
    return html.escape(str(s))


def _deviation(value: float, true: float, absolute: bool) -> str:
    if not (math.isfinite(value) and math.isfinite(true)):
        return ""
    if absolute:
        return f' <span class="muted">({value - true:+.2g})</span>'
    if true == 0:
        return ""
    return f' <span class="muted">({100 * (value - true) / abs(true):+.2g} %)</span>'


# -- tables ---------------------------------------------------------------------------------

_MODEL_ROWS: tuple[tuple[str, str, bool], ...] = (
    # (summary key, label, deviation from truth shown as an absolute difference)
    ("k1_1/s2", "k<sub>1</sub> [1/s²]", False),
    ("k2_1/s", "k<sub>2</sub> [1/s]", False),
    ("k_rad/m", "k [rad/m]", False),
    ("f_n_Hz", "f<sub>n</sub> [Hz]", False),
    ("zeta", "ζ [-]", False),
    ("roll_gradient_deg/g", "roll gradient [deg/g]", False),
    ("gain_1Hz_deg/g", "gain at 1 Hz [deg/g]", False),
    ("phase_1Hz_deg", "phase at 1 Hz [deg]", True),
    ("response_time_90_s", "response time (90 %) [s]", False),
)


def _model_table(ident: Identification, truth: RollModel | None,
                 frf: FrequencyResponseEstimate) -> str:
    cols: list[tuple[str, MethodResult | None, RollModel | None]] = [
        (method_label(key, r), r, r.model) for key, r in ident.methods.items()]
    if truth is not None:
        cols.append(("true model", None, truth))
    head = "".join(f"<th>{_e(c[0])}</th>" for c in cols)
    out = [f'<table id="models"><tr><th class="l">quantity</th>{head}</tr>']
    summaries = [m.summary() if m is not None else None for _, _, m in cols]
    true_summary = summaries[-1] if truth is not None else None
    for key, label, absolute in _MODEL_ROWS:
        cells = []
        for s in summaries:
            if s is None:
                cells.append("<td>—</td>")
                continue
            dev = ("" if true_summary is None or s is true_summary
                   else _deviation(s[key], true_summary[key], absolute))
            cells.append(f"<td>{_fmt(s[key])}{dev}</td>")
        out.append(f'<tr><th class="l">{label}</th>{"".join(cells)}</tr>')

    def verdict_row(label: str, fn) -> None:
        cells = "".join(f"<td>{fn(r)}</td>" if r is not None else '<td class="muted">—</td>'
                        for _, r, _ in cols)
        out.append(f'<tr><th class="l">{label}</th>{cells}</tr>')

    verdict_row("valid", lambda r: '<span class="ok">yes</span>' if r.valid
                else '<span class="bad">no</span>')
    verdict_row("reasons", lambda r: ('<ul class="reasons">' + "".join(
        f"<li>{_e(x)}</li>" for x in r.reasons) + "</ul>") if r.reasons else "—")
    verdict_row("identifiable", lambda r: _e(r.identifiable))
    verdict_row("model used for φ", lambda r: _e(r.model_used))
    verdict_row("roll gradient used [deg/g]", lambda r: _fmt(r.gradient_deg_per_g))
    verdict_row("configuration", lambda r: _e(r.config))
    for p, lab in (("k1", "k<sub>1</sub>"), ("k2", "k<sub>2</sub>"), ("k", "k")):
        verdict_row(f"settle time {lab} [s]", lambda r, p=p: _fmt(r.settle.get(p)))
    verdict_row("settle time, all [s]", lambda r: _fmt(r.settle_time))

    # An independent check of every model: its distance from the data's own estimate.
    hi = frf.compare_band[1]
    band = f"coherence ≥ {COHERENCE_OK}, f ≤ {_fmt(hi, 3)} Hz"
    comps = [frf.compare(m.frequency_response(frf.f)) if m is not None else None
             for _, _, m in cols]
    for key, label in (("median_gain_err_pct", f"vs data: median gain error [%] ({band})"),
                       ("median_phase_err_deg", f"vs data: median phase error [deg] ({band})"),
                       ("n_points", "vs data: points compared")):
        cells = "".join(f"<td>{_fmt(c[key], 3)}</td>" if c is not None else "<td>—</td>"
                        for c in comps)
        out.append(f'<tr><th class="l">{label}</th>{cells}</tr>')
    out.append("</table>")
    return "\n".join(out)


def _reference_values(reference_figures: Mapping[str, Any] | None, key: str,
                      r: MethodResult) -> dict[str, float] | None:
    if not reference_figures:
        return None
    ref = reference_figures.get(key, reference_figures.get(r.method))
    if ref is None:
        return None
    if isinstance(ref, ErrorFigures):
        return ref.as_dict()
    return {k: float(v) for k, v in dict(ref).items()}


_ERROR_COLS = (
    ("max_abs_e_phi_deg", "max |e<sub>φ</sub>| [deg]"),
    ("max_abs_e_phi_pct", "max |e<sub>φ</sub>| / max |φ| [%]"),
    ("rms_e_phi_deg", "RMS e<sub>φ</sub> [deg]"),
    ("max_abs_e_phidot_deg_s", "max |e<sub>φ̇</sub>| [deg/s]"),
)


def _error_table(ident: Identification, settle: float | None,
                 reference_figures: Mapping[str, Any] | None) -> str:
    rec = ident.record
    if rec.roll_angle is None:
        rows = []
        for key, r in ident.methods.items():
            t0 = error_start(r, settle)
            sel = r.t >= t0
            e = rec.roll_rate[sel] - r.roll_rate[sel]
            val = math.degrees(float(np.nanmax(np.abs(e)))) if np.isfinite(e).any() else math.nan
            rows.append(f'<tr><td class="l">{_e(method_label(key, r))}</td><td>{_fmt(t0)}</td>'
                        f"<td>{_fmt(val, 3)}</td></tr>")
        return ('<p class="note" id="no-reference">This record has no reference roll angle, so '
                "the roll-angle error e<sub>φ</sub> cannot be computed. The roll-rate residual "
                "below compares the measured roll rate with each method's estimate.</p>"
                '<table id="errors"><tr><th class="l">method</th><th>from [s]</th>'
                "<th>max |φ̇<sub>meas</sub> − φ̂̇| [deg/s]</th></tr>" + "".join(rows) + "</table>")
    refs = {key: _reference_values(reference_figures, key, r) for key, r in ident.methods.items()}
    with_ref = any(v is not None for v in refs.values())
    head = ['<th class="l">method</th><th class="l">roll angle from</th><th>from [s]</th>']
    for _, label in _ERROR_COLS:
        head.append(f"<th>{label}</th>")
        if with_ref:
            head.append(f"<th>{label} <br>{_REFERENCE_LABEL}</th>")
    out = ['<table id="errors"><tr>' + "".join(head) + "</tr>"]
    for key, r in ident.methods.items():
        t0 = error_start(r, settle)
        for which in ("online", "online, fused", "final model"):
            final, fused = which == "final model", which == "online, fused"
            if fused and (r.roll_angle_fused is None
                          or not np.isfinite(r.roll_angle_fused).all()):
                continue
            ef = r.errors(rec.roll_angle, rec.roll_rate, t_from=t0, final=final,
                          fused=fused).as_dict()
            ref = refs[key] if which == "online" else None
            cells = [f'<td class="l">{_e(method_label(key, r))}</td>',
                     f'<td class="l">{which}</td>',
                     f"<td>{_fmt(t0)}</td>"]
            for col, _ in _ERROR_COLS:
                cells.append(f"<td>{_fmt(ef[col], 3)}</td>")
                if with_ref:
                    cells.append(f'<td class="muted">{_fmt(ref.get(col), 3)}</td>' if ref
                                 else "<td>—</td>")
            out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    note = ("<p>Errors after each method's settle time (or the given start) against the "
            "record's reference; <i>online</i> is φ̂ computed causally with the parameters as "
            "they evolved (the paper's figures), <i>online, fused</i> is that estimate fused "
            "causally with the measured roll rate (complementary filter), <i>final model</i> "
            "is the roll angle of the model finally used over the whole record (a dynamic "
            "model re-simulated, or the roll gradient fused with the roll rate).")
    if with_ref:
        note += " The <i>reference</i> columns are the figures supplied for comparison."
    return note + "</p>\n" + "\n".join(out)


def _record_section(ident: Identification) -> str:
    rec = ident.record
    rows = [("source", _e(rec.source)), ("samples", _fmt(rec.n)),
            ("sample rate [Hz]", _fmt(rec.fs)), ("duration [s]", _fmt(rec.duration)),
            ("a<sub>y,m</sub> frame", _e(rec.ay_frame)),
            ("reference roll angle", "yes" if rec.roll_angle is not None else "no")]
    out = ['<table id="record">'] + [f'<tr><th class="l">{k}</th><td class="l">{v}</td></tr>'
                                     for k, v in rows] + ["</table>"]
    roles = [r for r in ("t", "ay", "roll_rate", "roll_angle", "speed", "steer")
             if r == "t" or getattr(rec, r) is not None]
    out.append('<table id="channels"><tr><th class="l">role</th><th class="l">channel</th>'
               '<th class="l">unit in the source</th></tr>')
    for role in roles:
        out.append(f'<tr><td class="l">{_e(role)}</td><td class="l">'
                   f'{_e(rec.channels.get(role, "—"))}</td>'
                   f'<td class="l">{_e(rec.units.get(role, "—"))}</td></tr>')
    out.append("</table>")
    notes = rec.meta.get("notes", [])
    if isinstance(notes, str):
        notes = [notes]
    if notes:
        out.append('<h3>Notes</h3><ul id="notes">' + "".join(f"<li>{_e(n)}</li>" for n in notes)
                   + "</ul>")
    extra = {k: v for k, v in rec.meta.items() if k != "notes"
             and isinstance(v, str | int | float | bool)}
    if extra:
        out.append("<details><summary>Other metadata</summary><table>" + "".join(
            f'<tr><th class="l">{_e(k)}</th><td class="l">{_e(v)}</td></tr>'
            for k, v in extra.items()) + "</table></details>")
    return "\n".join(out)


def _verdict_section(ident: Identification) -> str:
    """What the record identifies, why, and what was done to the signals first."""
    v = ident.identifiability or {}
    out = []
    if v.get("identifiable"):
        out.append(f'<p id="verdict">Identifiable from this record: <b>{_e(v["identifiable"])}'
                   "</b> (dynamic: k1, k2, k; gradient: only k/k1; none: nothing).</p>")
        out.append('<ul id="verdict-reasons">' + "".join(
            f"<li>{_e(x)}</li>" for x in v.get("reasons", [])) + "</ul>")
    wins = v.get("windows") or []
    if wins:
        out.append('<table id="windows"><tr><th>window [s]</th><th class="l">identifiable</th>'
                   "</tr>" + "".join(
                       f"<tr><td>{w['t_start_s']:.1f}–{w['t_end_s']:.1f}</td>"
                       f'<td class="l">{_e(w["identifiable"])}</td></tr>' for w in wins)
                   + "</table>")
    if ident.notes:
        out.append('<h3>Preprocessing</h3><ul id="preprocessing">' + "".join(
            f"<li>{_e(n)}</li>" for n in ident.notes) + "</ul>")
    return "\n".join(out)


def _diagnostics_section(ident: Identification) -> str:
    out = []
    for key, r in ident.methods.items():
        items = {k: v for k, v in r.diagnostics.items()
                 if isinstance(v, str | int | float | bool | np.number)}
        if not items:
            continue
        out.append(f"<details><summary>Diagnostics: {_e(method_label(key, r))}</summary><table>"
                   + "".join(f'<tr><th class="l">{_e(k)}</th><td>{_fmt(v)}</td></tr>'
                             for k, v in items.items()) + "</table></details>")
    return "\n".join(out)


def _frf_note(frf: FrequencyResponseEstimate) -> str:
    if frf.kind == "roll_angle/ay":
        how = ("Welch H1 estimate of the reference roll angle over a<sub>y,m</sub>")
    else:
        how = ("Welch H1 estimate of the measured roll rate over d(a<sub>y,m</sub>)/dt (central "
               "difference, corrected for its sinc bias); multiplying input and output by s "
               "leaves G<sub>φ</sub> unchanged, so no reference angle is needed")
    good = frf.good()
    rng = (f"{_fmt(frf.f[good].min(), 3)}–{_fmt(frf.f[good].max(), 3)} Hz" if good.any()
           else "nowhere")
    return (f'<p id="frf-note">Data frequency response: {how}; {frf.nperseg} samples per '
            f"segment, Hann window, 50 % overlap, resolution {_fmt(frf.resolution, 3)} Hz. "
            f"Coherence ≥ {COHERENCE_OK}: {rng}.</p>")


# -- page -----------------------------------------------------------------------------------

def _png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi)
    return buf.getvalue()


def _css() -> str:
    return resources.files("rollid.report").joinpath("templates/report.css").read_text("utf-8")


def render_html(
    identification: Identification, pngs: Mapping[str, bytes], *, title: str | None = None,
    settle: float | None = None, truth: RollModel | None = None,
    reference_figures: Mapping[str, Any] | None = None,
    frf: FrequencyResponseEstimate | None = None,
) -> str:
    """The report page as a string, with the PNG figures ``pngs`` embedded as data URIs."""
    from .. import __version__

    ident = identification
    rec = ident.record
    if frf is None:
        frf = estimate_frf(rec)
    title = title or f"rollid report — {rec.source}"
    figs_html = []
    for i, key in enumerate(k for k in FIGURE_KEYS if k in pngs):
        data = base64.b64encode(pngs[key]).decode("ascii")
        cap = _CAPTIONS.get(key, key).format(coh=COHERENCE_OK)
        figs_html.append(f'<figure id="fig-{key}"><img alt="{_e(key)}" '
                         f'src="data:image/png;base64,{data}"><figcaption>Figure {i + 1}. {cap}'
                         "</figcaption></figure>")
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    methods = ", ".join(method_label(k, r) for k, r in ident.methods.items()) or "none"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title>",
        f"<style>\n{_css()}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        f'<p class="sub">Roll model φ̈ = −k<sub>1</sub>·φ − k<sub>2</sub>·φ̇ + k·a<sub>y,m</sub>, '
        f"G<sub>φ</sub>(s) = k/(s² + k<sub>2</sub>s + k<sub>1</sub>). Methods: {_e(methods)}.</p>",
        "<h2>Identified models</h2>",
        _verdict_section(ident),
        _model_table(ident, truth, frf),
        _frf_note(frf),
        "<h2>Roll-angle and roll-rate errors</h2>",
        _error_table(ident, settle, reference_figures),
        "<h2>Record</h2>",
        _record_section(ident),
        _diagnostics_section(ident),
        "<h2>Figures</h2>",
        *figs_html,
        f"<footer>Generated by rollid {_e(__version__)} on {stamp}.</footer>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def write_report(
    identification: Identification, out_dir: str | pathlib.Path, *, title: str | None = None,
    settle: float | None = None, truth: RollModel | None = None,
    reference_figures: Mapping[str, Any] | None = None,
) -> dict[str, pathlib.Path]:
    """Write the figures as PNGs and a self-contained ``index.html`` into ``out_dir``.

    Returns the written paths keyed by figure name (see ``FIGURE_KEYS``) and
    ``"index.html"``.  ``settle`` [s]: where the error figures start (default: each
    method's settle time); ``truth``: the true model of a simulated drive;
    ``reference_figures``: error figures to show beside ours, keyed by method
    (e.g. :data:`PAPER_FIGURES`), each an ``ErrorFigures`` or a dict with its
    ``as_dict()`` keys.
    """
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frf = estimate_frf(identification.record)
    figs = figures(identification, settle=settle, truth=truth, frf=frf)
    paths: dict[str, pathlib.Path] = {}
    pngs: dict[str, bytes] = {}
    for key, fig in figs.items():
        pngs[key] = _png_bytes(fig)
        path = out / f"{key}.png"
        path.write_bytes(pngs[key])
        paths[key] = path
    page = render_html(identification, pngs, title=title, settle=settle, truth=truth,
                       reference_figures=reference_figures, frf=frf)
    index = out / "index.html"
    index.write_text(page, encoding="utf-8")
    paths["index.html"] = index
    return paths
