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
import json
import math
import pathlib
from collections.abc import Mapping
from importlib import resources
from typing import Any

import numpy as np

from ..io.safe_write import MANIFEST, AtomicWrite, check_outputs
from ..io.writers import model_values, results_dict
from ..model import RollModel
from ..numfmt import fmt
from ..result import ErrorFigures, Identification, MethodResult
from .figures import FIGURE_KEYS, figures, method_label
from .frf import COHERENCE_OK, FrequencyResponseEstimate, estimate_frf

__all__ = ["PAPER_ERROR_WINDOW", "PAPER_FIGURES", "render_html", "report_files", "write_report"]

#: The paper's reported errors after settling (Tafner et al. 2012, §6), for ``reference_figures``.
PAPER_FIGURES: dict[str, dict[str, float]] = {
    "rls": {"max_abs_e_phi_deg": 0.08, "max_abs_e_phi_pct": 4.0, "max_abs_e_phidot_deg_s": 0.99},
    "smo": {"max_abs_e_phi_deg": 0.04, "max_abs_e_phi_pct": 2.0, "max_abs_e_phidot_deg_s": 0.42},
}

#: How the paper's figures were formed, in its words (§6), printed beside them.
PAPER_ERROR_WINDOW = ("the paper's figures: max |e| of the online estimates \"after a settling "
                      "time of the parameter identification algorithms\" (no number given), "
                      "e_φ in % of the manoeuvre's max |φ|")

_CAPTIONS = {
    "signals": "Measured signals (cf. the paper's Fig. 4).",
    "roll_angle": "The roll angle each method finally gives — its dynamic model, or the roll "
                  "gradient fused with the roll rate — over the reference roll angle, and its "
                  "error (methods giving the same series share a line).",
    "parameters": "Convergence of the identified parameters (cf. Fig. 5).",
    "roll_rate_error": "Roll-rate error e<sub>φ̇</sub> = φ̇ − φ̂̇ of the online estimates "
                       "of valid dynamic models (cf. Fig. 6).",
    "roll_angle_error": "Roll-angle error e<sub>φ</sub> = φ − φ̂ of the online estimates "
                        "of valid dynamic models (cf. Fig. 7).",
    "bode": "Bode plot of the identified models against the frequency response estimated from "
            "the data (cf. Fig. 8). Black points: coherence ≥ {coh}; grey: below.",
}

_REFERENCE_LABEL = "reference"


def _fmt(x: Any, key: str | None = None, digits: int | None = None) -> str:
    """A number rounded as in the CLI table (:func:`rollid.numfmt.fmt`); nan/None as —."""
    if isinstance(x, str):
        return html.escape(x)
    return fmt(x, key, digits=digits, missing="—")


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
    # (JSON key, label, deviation from truth shown as an absolute difference)
    ("k1", "k<sub>1</sub> [1/s²]", False),
    ("k2", "k<sub>2</sub> [1/s]", False),
    ("k", "k [rad/m]", False),
    ("f_n_Hz", "f<sub>n</sub> [Hz]", False),
    ("damping_ratio", "ζ [-]", False),
    ("roll_gradient_deg_per_g", "roll gradient [deg/g]", False),
    ("gain_1Hz_deg_per_g", "gain at 1 Hz [deg/g]", False),
    ("phase_1Hz_deg", "phase at 1 Hz [deg]", True),
    ("response_time_90_s", "response time (90 %) [s]", False),
)


def _table(html_id: str, rows: list[str]) -> str:
    """A table in a box that scrolls sideways on a narrow page instead of being clipped."""
    return (f'<div class="scroll"><table id="{html_id}">' + "\n".join(rows)
            + "</table></div>")


_CI_LABELS = (("k1", "k<sub>1</sub>"), ("k2", "k<sub>2</sub>"), ("k", "k"),
              ("f_n_Hz", "f<sub>n</sub>"), ("damping_ratio", "ζ"),
              ("roll_gradient_deg_per_g", "gradient"), ("gain_1Hz_deg_per_g", "gain 1 Hz"),
              ("phase_1Hz_deg", "phase 1 Hz"))


def _intervals_cell(entry: Mapping[str, Any]) -> str:
    """The method's 95 % intervals (the JSON entry's ``*_ci95``), one line per figure."""
    items = [f"<li>{lab} [{_fmt(entry[key + '_ci95'][0], key)}, "
             f"{_fmt(entry[key + '_ci95'][1], key)}]</li>"
             for key, lab in _CI_LABELS if entry.get(key + "_ci95") is not None]
    return f'<ul class="reasons">{"".join(items)}</ul>' if items else "—"


def _model_table(ident: Identification, data: Mapping[str, Any], truth: RollModel | None,
                 frf: FrequencyResponseEstimate) -> str:
    entries = data["methods"]
    cols: list[tuple[str, MethodResult | None, RollModel | None, Mapping[str, Any]]] = [
        (method_label(key, r), r, r.model, entries[key]) for key, r in ident.methods.items()]
    if truth is not None:
        cols.append(("true model", None, truth, model_values(truth)))
    head = "".join(f"<th>{_e(c[0])}</th>" for c in cols)
    out = [f'<tr><th class="l">quantity</th>{head}</tr>']
    true_vals = model_values(truth) if truth is not None else None
    for key, label, absolute in _MODEL_ROWS:
        cells = []
        for _, r, m, vals in cols:
            if m is None:
                cells.append("<td>—</td>")
                continue
            dev = ("" if true_vals is None or r is None
                   else _deviation(vals[key], true_vals[key], absolute))
            cells.append(f"<td>{_fmt(vals[key], key)}{dev}</td>")
        out.append(f'<tr><th class="l">{label}</th>{"".join(cells)}</tr>')

    def verdict_row(label: str, fn) -> None:
        cells = "".join(f"<td>{fn(r, v)}</td>" if r is not None else '<td class="muted">—</td>'
                        for _, r, _, v in cols)
        out.append(f'<tr><th class="l">{label}</th>{cells}</tr>')

    verdict_row("valid", lambda r, v: '<span class="ok">yes</span>' if r.valid
                else '<span class="bad">no</span>')
    verdict_row("reasons", lambda r, v: ('<ul class="reasons">' + "".join(
        f"<li>{_e(x)}</li>" for x in r.reasons) + "</ul>") if r.reasons else "—")
    verdict_row("95 % intervals", lambda r, v: _intervals_cell(v))
    verdict_row("identifiable", lambda r, v: _e(r.identifiable))
    verdict_row("model used for φ", lambda r, v: _e(r.model_used))
    verdict_row("roll gradient used [deg/g]",
                lambda r, v: _fmt(v["roll_gradient_used_deg_per_g"],
                                  "roll_gradient_used_deg_per_g"))
    verdict_row("k from", lambda r, v: _e(v.get("k_source") or "estimated by the method"))
    verdict_row("configuration", lambda r, v: _e(r.config))
    for p, lab in (("k1", "k<sub>1</sub>"), ("k2", "k<sub>2</sub>"), ("k", "k")):
        verdict_row(f"settle time {lab} [s]",
                    lambda r, v, p=p: _fmt(v["settle_s"].get(p), "settle_time_s"))
    verdict_row("settle time, all [s]", lambda r, v: _fmt(v["settle_time_s"], "settle_time_s"))

    # An independent check of every model: its distance from the data's own estimate.
    hi = frf.compare_band[1]
    band = f"coherence ≥ {COHERENCE_OK}, f ≤ {_fmt(hi, digits=3)} Hz"
    comps = [frf.compare(m.frequency_response(frf.f)) if m is not None else None
             for _, _, m, _ in cols]
    for key, label in (("median_gain_err_pct", f"vs data: median gain error [%] ({band})"),
                       ("median_phase_err_deg", f"vs data: median phase error [deg] ({band})"),
                       ("n_points", "vs data: points compared")):
        cells = "".join(f"<td>{_fmt(c[key], digits=3)}</td>" if c is not None else "<td>—</td>"
                        for c in comps)
        out.append(f'<tr><th class="l">{label}</th>{cells}</tr>')
    return _table("models", out)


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
#: (JSON key, row label) in the order shown: the roll angle used first.
_ERROR_GROUPS = (("errors_final", "roll angle used"), ("errors", "online"),
                 ("errors_fused", "online, fused"))


def _error_table(ident: Identification, data: Mapping[str, Any],
                 reference_figures: Mapping[str, Any] | None) -> str:
    rec = ident.record
    entries = data["methods"]
    window = f'<p class="window">Error window: {_e(data.get("error_window", ""))}.</p>'
    if rec.roll_angle is None:
        rows = []
        for key, r in ident.methods.items():
            res = entries[key]["roll_rate_residual"]
            rows.append(f'<tr><td class="l">{_e(method_label(key, r))}</td>'
                        f'<td>{_fmt(res["t_from_s"], "t_from_s")}</td>'
                        f'<td>{_fmt(res["max_abs_deg_s"], "max_abs_e_phidot_deg_s")}</td></tr>')
        return ('<p class="note" id="no-reference">This record has no reference roll angle, so '
                "the roll-angle error e<sub>φ</sub> cannot be computed. The roll-rate residual "
                "below compares the measured roll rate with each method's online estimate.</p>"
                + _table("errors", ['<tr><th class="l">method</th><th>from [s]</th>'
                                    "<th>max |φ̇<sub>meas</sub> − φ̂̇| [deg/s]</th></tr>", *rows])
                + window)
    refs = {key: _reference_values(reference_figures, key, r) for key, r in ident.methods.items()}
    with_ref = any(v is not None for v in refs.values())
    head = ['<th class="l">method</th><th class="l">roll angle</th><th>from [s]</th>']
    for _, label in _ERROR_COLS:
        head.append(f"<th>{label}</th>")
        if with_ref:
            head.append(f"<th>{label} <br>{_REFERENCE_LABEL}</th>")
    out = ["<tr>" + "".join(head) + "</tr>"]
    notes = []
    for key, r in ident.methods.items():
        m = entries[key]
        for which, label in _ERROR_GROUPS:
            ef = m.get(which)
            if not ef:
                continue
            invalid = which == "errors" and not m["errors_online_valid"]
            if invalid:
                notes.append(f"{method_label(key, r)}: the online estimate is not a valid "
                             "dynamic model; its figures (greyed) are not results.")
            ref = refs[key] if which == "errors" else None
            what = label + (" (invalid, not used)" if invalid else "")
            if which == "errors_final":
                what = "used"   # what it is, is said in the headline above
            cells = [f'<td class="l">{_e(method_label(key, r))}</td>',
                     f'<td class="l">{_e(what)}</td>',
                     f'<td>{_fmt(ef["t_from_s"], "t_from_s")}</td>']
            for col, _ in _ERROR_COLS:
                cells.append(f"<td>{_fmt(ef[col], col)}</td>")
                if with_ref:
                    cells.append(f'<td class="muted">{_fmt(ref.get(col), col)}</td>' if ref
                                 else "<td>—</td>")
            cls = ' class="invalid"' if invalid else (' class="used"'
                                                      if which == "errors_final" else "")
            out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
    note = ("<p>Errors against the record's reference. <i>used</i> is the roll angle the "
            "method finally gives over the whole record (a dynamic model re-simulated, or the "
            "roll gradient fused with the roll rate: see <i>Roll angle</i> above); "
            "<i>online</i> is φ̂ computed causally "
            "with the parameters as they evolved (the paper's figures); <i>online, fused</i> "
            "is that estimate fused causally with the measured roll rate (complementary "
            "filter).")
    if with_ref:
        note += " The <i>reference</i> columns are the figures supplied for comparison"
        if reference_figures is PAPER_FIGURES:
            note += f" ({_e(PAPER_ERROR_WINDOW)})"
        note += "."
    note += "</p>"
    extra = "".join(f'<p class="muted">{_e(n)}</p>' for n in notes)
    return note + window + "\n" + _table("errors", out) + extra


def _headline(ident: Identification, data: Mapping[str, Any]) -> str:
    """What the reader came for: the roll angle each method gives, and how good it is."""
    items = []
    for key, r in ident.methods.items():
        m = data["methods"][key]
        used = m["roll_angle_used"]
        text = f"<b>{_e(method_label(key, r))}</b>: {_e(used['description'])}"
        e = used.get("errors")
        if e:
            text += (f" — vs the reference: max |e<sub>φ</sub>| "
                     f"{_fmt(e['max_abs_e_phi_deg'], 'max_abs_e_phi_deg')} deg, RMS "
                     f"{_fmt(e['rms_e_phi_deg'], 'rms_e_phi_deg')} deg")
        for n in m.get("notes") or []:
            if "not causal" in n:
                text += f' <span class="muted">({_e(n)})</span>'
        items.append(f"<li>{text}</li>")
    return '<ul id="headline">' + "".join(items) + "</ul>"


def _road_section(data: Mapping[str, Any]) -> str:
    """Roll to the horizontal and road bank (rollid.road), from the JSON's ``road``."""
    road = data.get("road")
    if not road:
        return ""
    ref = {"horizontal": "to the horizontal (an INS): the bank was taken out of it for the "
                         "methods' body roll, and the roll to the horizontal is compared "
                         "with it as given",
           "road": "body roll relative to the road: the methods' figures compare with it"
           }[road["reference_frame"]]
    rows = [f"<li>Road bank {_fmt(road['bank_deg_min'], digits=3)} to "
            f"{_fmt(road['bank_deg_max'], digits=3)} deg (mean "
            f"{_fmt(road['bank_deg_mean'], digits=3)} deg; {_e(road['bank_body_model'])} "
            "body model); roll rate "
            + ("corrected for the bank's rate" if road["roll_rate_corrected_for_bank"]
               else "left as measured") + ".</li>",
            f"<li>Roll to the horizontal (series <code>roll_angle_abs</code>) from "
            f"{_e(road['roll_horizontal_source'])}.</li>",
            f"<li>Reference roll angle taken as {_e(ref)}.</li>"]
    ef = road.get("roll_angle_abs_vs_reference")
    if ef:
        rows.append(f"<li>Roll to the horizontal against the reference: max |e<sub>φ</sub>| "
                    f"{_fmt(ef['max_abs_e_phi_deg'], 'max_abs_e_phi_deg')} deg, RMS "
                    f"{_fmt(ef['rms_e_phi_deg'], 'rms_e_phi_deg')} deg ({_e(ef['window'])}"
                    ").</li>")
    return '<h2>Road</h2><ul id="road">' + "".join(rows) + "</ul>"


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
    rng = (f"{_fmt(frf.f[good].min(), digits=3)}–{_fmt(frf.f[good].max(), digits=3)} Hz"
           if good.any() else "nowhere")
    return (f'<p id="frf-note">Data frequency response: {how}; {frf.nperseg} samples per '
            f"segment, Hann window, 50 % overlap, resolution {_fmt(frf.resolution, digits=3)} Hz. "
            f"Coherence ≥ {COHERENCE_OK}: {rng}.</p>")


def report_data(ident: Identification, settle: float | None) -> dict[str, Any]:
    """:func:`rollid.io.results_dict` for ``settle`` given as a record time [s]."""
    rel = None if settle is None else float(settle) - float(ident.record.t[0])
    return results_dict(ident, settle=rel)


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
    data: Mapping[str, Any] | None = None,
) -> str:
    """The report page as a string, with the PNG figures ``pngs`` embedded as data URIs.

    ``data``: the :func:`rollid.io.results_dict` of this identification (computed with
    ``settle`` when not given), the one source of every number on the page.
    """
    from .. import __version__

    ident = identification
    rec = ident.record
    if frf is None:
        frf = estimate_frf(rec)
    if data is None:
        data = report_data(ident, settle)
    title = title or f"rollid report — {rec.source}"
    figs_html = []
    for i, key in enumerate(k for k in FIGURE_KEYS if k in pngs):
        b64 = base64.b64encode(pngs[key]).decode("ascii")
        cap = _CAPTIONS.get(key, key).format(coh=COHERENCE_OK)
        figs_html.append(f'<figure id="fig-{key}"><img alt="{_e(key)}" '
                         f'src="data:image/png;base64,{b64}"><figcaption>Figure {i + 1}. {cap}'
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
        "<h2>Roll angle</h2>",
        _headline(ident, data),
        "<h2>Identified models</h2>",
        _verdict_section(ident),
        _model_table(ident, data, truth, frf),
        _frf_note(frf),
        "<h2>Roll-angle and roll-rate errors</h2>",
        _error_table(ident, data, reference_figures),
        _road_section(data),
        "<h2>Record</h2>",
        _record_section(ident),
        _diagnostics_section(ident),
        "<h2>Figures</h2>",
        *figs_html,
        f"<footer>Generated by rollid {_e(__version__)} on {stamp}.</footer>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def report_files() -> list[str]:
    """The names of the files :func:`write_report` puts into its folder."""
    return ["index.html", *(f"{key}.png" for key in FIGURE_KEYS), MANIFEST]


def write_report(
    identification: Identification, out_dir: str | pathlib.Path, *, title: str | None = None,
    settle: float | None = None, truth: RollModel | None = None,
    reference_figures: Mapping[str, Any] | None = None,
    data: Mapping[str, Any] | None = None, force: bool = False,
) -> dict[str, pathlib.Path]:
    """Write the figures as PNGs and a self-contained ``index.html`` into ``out_dir``.

    Returns the written paths keyed by figure name (see ``FIGURE_KEYS``) and
    ``"index.html"``.  ``settle`` [s]: where the error figures start (default: each
    method's settle time); ``truth``: the true model of a simulated drive;
    ``reference_figures``: error figures to show beside ours, keyed by method
    (e.g. :data:`PAPER_FIGURES`), each an ``ErrorFigures`` or a dict with its
    ``as_dict()`` keys; ``data``: the :func:`rollid.io.results_dict` already computed
    for the JSON and the CLI table (same ``settle``), so the page shows the same numbers.

    The folder is rollid's: the report is built in a temporary sibling folder and
    replaces a missing, empty or earlier rollid report folder as a whole (no stale
    files).  A folder holding files rollid did not write is refused with
    :class:`~rollid.io.safe_write.OutputError`; ``force=True`` writes the report's files
    beside them and deletes none of them.
    """
    from .. import __version__

    out = pathlib.Path(out_dir)
    check_outputs((), folders={out: report_files()}, force=force)
    frf = estimate_frf(identification.record)
    if data is None:
        data = report_data(identification, settle)
    figs = figures(identification, settle=settle, truth=truth, frf=frf)
    paths: dict[str, pathlib.Path] = {}
    with AtomicWrite() as tx:
        tmp = tx.folder(out, force=force)
        pngs: dict[str, bytes] = {}
        for key, fig in figs.items():
            pngs[key] = _png_bytes(fig)
            (tmp / f"{key}.png").write_bytes(pngs[key])
            paths[key] = out / f"{key}.png"
        page = render_html(identification, pngs, title=title, settle=settle, truth=truth,
                           reference_figures=reference_figures, frf=frf, data=data)
        (tmp / "index.html").write_text(page, encoding="utf-8")
        paths["index.html"] = out / "index.html"
        # The mark by which a rerun knows this folder (and which files in it) are rollid's.
        (tmp / MANIFEST).write_text(json.dumps({
            "written_by": f"rollid {__version__}", "file": "index.html",
            "bytes": len(page.encode("utf-8")), "format": "report",
            "files": [p.name for p in paths.values()],
        }, indent=2) + "\n", encoding="utf-8")
    return paths
