"""rollid.identify on a known linear plant, then the report of what it found."""

from __future__ import annotations

import numpy as np
import pytest
from report_helpers import TRUTH, first_number, html_tables, paper_like_ay

from rollid.identify import identify
from rollid.report import FIGURE_KEYS, PAPER_FIGURES, estimate_frf, write_report


@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    t, ay, _ = paper_like_ay()
    phi, phid = TRUTH.simulate(ay, t[1] - t[0])
    ident = identify(t, ay, phid, roll_angle=phi, source="linear plant")
    out = tmp_path_factory.mktemp("e2e")
    paths = write_report(ident, out, truth=TRUTH, reference_figures=PAPER_FIGURES)
    return ident, paths, paths["index.html"].read_text("utf-8")


def test_report_of_a_real_identification(e2e) -> None:
    ident, paths, text = e2e
    assert set(paths) == {*FIGURE_KEYS, "index.html"}
    rows = {r[0]: r[1:] for r in html_tables(text)["models"][1:]}
    labels = html_tables(text)["models"][0][1:]
    assert labels[-1] == "true model"
    for i, key in enumerate(ident.methods):
        r = ident[key]
        assert r.model is not None and r.valid
        assert first_number(rows["k1 [1/s²]"][i]) == pytest.approx(r.model.k1, rel=1e-3)
        # The identified model agrees with the data's own frequency response, where the
        # data is trustworthy: an independent check of the identification and the report.
        assert first_number(next(v for k, v in rows.items()
                                 if k.startswith("vs data: median gain"))[i]) < 2.0
    errs = html_tables(text)["errors"]
    assert len(errs) == 1 + 3 * len(ident.methods)  # online, online fused, final model


def test_identified_models_sit_on_the_h1_estimate(e2e) -> None:
    ident, _, _ = e2e
    est = estimate_frf(ident.record)
    sel = (est.f > 0.1) & (est.f < 4.0) & (est.coherence > 0.95)
    for r in ident:
        ratio = est.h[sel] / r.model.frequency_response(est.f[sel])
        assert np.median(np.abs(np.abs(ratio) - 1)) < 0.02


def test_report_states_the_verdict_and_the_model_used(e2e) -> None:
    ident, _, text = e2e
    assert ident.identifiability["identifiable"] == "dynamic"
    assert 'id="verdict"' in text and "<b>dynamic</b>" in text
    rows = {r[0]: r[1:] for r in html_tables(text)["models"][1:]}
    assert [c.strip() for c in rows["model used for φ"][:2]] == ["dynamic", "dynamic"]
