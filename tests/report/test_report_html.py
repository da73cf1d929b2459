"""write_report: files, self-containment and table values against independent truths."""

from __future__ import annotations

import base64
import io
import re

import numpy as np
import pytest
from matplotlib.image import imread
from report_helpers import TRUTH, first_number, html_tables, make_identification

from rollid import Identification, Record
from rollid.report import FIGURE_KEYS, PAPER_FIGURES, write_report


@pytest.fixture(scope="session")
def report_ref(ident_ref, tmp_path_factory):
    out = tmp_path_factory.mktemp("report_ref")
    paths = write_report(ident_ref, out, truth=TRUTH, reference_figures=PAPER_FIGURES)
    return paths, paths["index.html"].read_text("utf-8")


@pytest.fixture(scope="session")
def report_noref(ident_noref, tmp_path_factory):
    out = tmp_path_factory.mktemp("report_noref") / "nested" / "dir"
    paths = write_report(ident_noref, out, title="Drive <B> & co")
    return paths, paths["index.html"].read_text("utf-8")


def _rows(table: list[list[str]]) -> dict[str, list[str]]:
    return {r[0]: r[1:] for r in table}


def test_files_written_and_are_pngs(report_ref, report_noref) -> None:
    for paths, _ in (report_ref, report_noref):
        assert set(paths) == {*FIGURE_KEYS, "index.html"}
        for key in FIGURE_KEYS:
            data = paths[key].read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n"
            img = imread(io.BytesIO(data), format="png")
            assert img.shape[0] > 300 and img.shape[1] > 600
            assert img[..., :3].std() > 0.05  # not a blank canvas


def test_html_is_self_contained(report_ref, report_noref) -> None:
    for paths, text in (report_ref, report_noref):
        assert "http://" not in text and "https://" not in text and "//" not in re.sub(
            r"data:image/png;base64,[A-Za-z0-9+/=]+", "", text).replace("<!DOCTYPE", "")
        assert "<link" not in text and "url(" not in text and "<script" not in text
        srcs = re.findall(r'\ssrc="([^"]*)"', text)
        assert len(srcs) == len(FIGURE_KEYS)
        for key, src in zip(FIGURE_KEYS, srcs, strict=True):
            assert src.startswith("data:image/png;base64,")
            # The embedded image is exactly the PNG written beside the page.
            assert base64.b64decode(src.split(",", 1)[1]) == paths[key].read_bytes()


def test_model_table_values(ident_ref, report_ref) -> None:
    _, text = report_ref
    t = html_tables(text)["models"]
    header, rows = t[0], _rows(t[1:])
    assert header[1:] == ["RLS (method 1)", "observer (method 2)", "true model"]
    models = [ident_ref["rls"].model, ident_ref["smo"].model, TRUTH]
    for label, get, tol in (
        ("k1 [1/s²]", lambda m: m.k1, 1e-3), ("k2 [1/s]", lambda m: m.k2, 1e-3),
        ("k [rad/m]", lambda m: m.k, 1e-3),
        ("fn [Hz]", lambda m: np.sqrt(m.k1) / (2 * np.pi), 1e-3),
        ("ζ [-]", lambda m: m.k2 / (2 * np.sqrt(m.k1)), 1e-3),
        ("roll gradient [deg/g]", lambda m: np.degrees(m.k / m.k1) * 9.80665, 1e-3),
        ("gain at 1 Hz [deg/g]",
         lambda m: np.degrees(abs(m.k / ((2j * np.pi) ** 2 + 2j * np.pi * m.k2 + m.k1)))
         * 9.80665, 1e-3),
    ):
        for cell, m in zip(rows[label], models, strict=True):
            assert first_number(cell) == pytest.approx(get(m), rel=tol), (label, cell)
    phase = [first_number(c) for c in rows["phase at 1 Hz [deg]"]]
    for p, m in zip(phase, models, strict=True):
        h = m.k / ((2j * np.pi) ** 2 + 2j * np.pi * m.k2 + m.k1)
        assert p == pytest.approx(np.degrees(np.angle(h)), abs=0.01)
    # Deviation from truth: RLS k1 = 201 against 200 is +0.5 %.
    assert "(+0.5 %)" in rows["k1 [1/s²]"][0]
    assert rows["valid"][:2] == ["yes", "yes"]
    assert rows["settle time, all [s]"][0] == f"{ident_ref['rls'].settle_time:.3g}"
    # Independent check against the data: the true model sits on the data's estimate.
    gain_err = [first_number(c) for c in
                next(v for k, v in rows.items() if k.startswith("vs data: median gain"))]
    assert gain_err[2] < 1.0 and all(g < 3.0 for g in gain_err)


def test_error_table_matches_result_errors(ident_ref, report_ref) -> None:
    _, text = report_ref
    t = html_tables(text)["errors"]
    header, body = t[0], t[1:]
    assert len(body) == 4
    col = {h: i for i, h in enumerate(header)}
    rec = ident_ref.record
    # The roll angle used comes first for each method.
    assert [row[1].split(":")[0] for row in body] == ["used", "online", "used", "online"]
    for row in body:
        key = "rls" if row[0].startswith("RLS") else "smo"
        r = ident_ref[key]
        final = row[1].startswith("used")
        ef = r.errors(rec.roll_angle, rec.roll_rate, final=final)
        # Independently of ErrorFigures: max |φ − φ̂| in deg, the online estimate from the
        # settle time + 2 s, the final model's over the whole record.
        phi = r.roll_angle_final if final else r.roll_angle
        start = rec.t[0] if final else r.settle_time + 2.0
        sel = r.t >= start
        assert first_number(row[col["from [s]"]]) == pytest.approx(start, abs=1e-3)
        assert first_number(row[col["max |eφ| [deg]"]]) == pytest.approx(
            np.degrees(np.max(np.abs(rec.roll_angle[sel] - phi[sel]))), rel=2e-3)
        assert first_number(row[col["max |eφ̇| [deg/s]"]]) == pytest.approx(
            ef.max_phidot_dps, rel=2e-3)
        paper = row[col["max |eφ| [deg] reference"]]
        if final:
            assert paper == "—"
        else:
            assert first_number(paper) == PAPER_FIGURES[key]["max_abs_e_phi_deg"]
            assert first_number(row[col["max |eφ̇| [deg/s] reference"]]) == PAPER_FIGURES[key][
                "max_abs_e_phidot_deg_s"]


def test_settle_argument_sets_the_error_start(ident_ref, tmp_path) -> None:
    paths = write_report(ident_ref, tmp_path, settle=60.0)
    t = html_tables(paths["index.html"].read_text("utf-8"))["errors"]
    col = {h: i for i, h in enumerate(t[0])}
    rec, r = ident_ref.record, ident_ref["rls"]
    sel = r.t >= 60.0
    want = np.degrees(np.max(np.abs(rec.roll_angle[sel] - r.roll_angle[sel])))
    row = t[2]      # RLS online; t[1] is the roll angle used
    assert row[1] == "online"
    assert first_number(t[1][col["from [s]"]]) == 60.0
    assert first_number(row[col["from [s]"]]) == 60.0
    assert first_number(row[col["max |eφ| [deg]"]]) == pytest.approx(want, rel=2e-3)
    assert "reference" not in " ".join(t[0])  # no reference figures given


def test_record_section(ident_ref, report_ref) -> None:
    _, text = report_ref
    tabs = html_tables(text)
    rec = _rows(tabs["record"])
    assert rec["source"] == ["test-drive.csv"]
    assert first_number(rec["samples"][0]) == ident_ref.record.n
    assert first_number(rec["sample rate [Hz]"][0]) == pytest.approx(ident_ref.record.fs)
    ch = _rows(tabs["channels"][1:])
    assert ch["ay"] == ["Car.ay", "m/s^2"] and ch["roll_rate"] == ["Car.RollVel", "deg/s"]
    assert ch["roll_angle"] == ["Car.Roll", "deg"] and ch["speed"] == ["Car.v", "km/h"]
    assert '<ul id="notes"><li>simulated drive</li></ul>' in text


def test_no_reference_report(ident_noref, report_noref) -> None:
    paths, text = report_noref
    assert paths["index.html"].parent.name == "dir"
    assert 'id="no-reference"' in text
    assert "<title>Drive &lt;B&gt; &amp; co</title>" in text  # escaped, not markup
    t = html_tables(text)["errors"]
    assert t[0] == ["method", "from [s]", "max |φ̇meas − φ̂̇| [deg/s]"]
    rec = ident_noref.record
    for row in t[1:]:
        r = ident_noref["rls" if row[0].startswith("RLS") else "smo"]
        sel = r.t >= r.settle_time + 2.0
        want = np.degrees(np.max(np.abs(rec.roll_rate[sel] - r.roll_rate[sel])))
        assert first_number(row[2]) == pytest.approx(want, rel=2e-3)
    assert "roll rate over d(a<sub>y,m</sub>)/dt" in text
    # No truth given: no truth column.
    assert html_tables(text)["models"][0][1:] == ["RLS (method 1)", "observer (method 2)"]


def test_invalid_method_and_hostile_strings(tmp_path) -> None:
    base = make_identification(reference=True, rls_valid=False, duration=30.0,
                               notes=("<script>alert(1)</script>",))
    rec = base.record
    hostile = Record(t=rec.t, ay=rec.ay, roll_rate=rec.roll_rate, roll_angle=rec.roll_angle,
                     source='<img src="http://evil">', meta=rec.meta)
    paths = write_report(Identification(hostile, base.methods), tmp_path)
    text = paths["index.html"].read_text("utf-8")
    assert "<script>" not in text and "&lt;script&gt;" in text
    assert 'src="http' not in text
    rows = _rows(html_tables(text)["models"][1:])
    assert rows["valid"] == ["no", "yes"]
    assert rows["reasons"][0] == "unstable discrete poles"
    assert rows["k1 [1/s²]"][0] == "—"
