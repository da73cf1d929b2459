"""One set of numbers: the JSON's figures appear, identically rounded, in the CLI table and
the HTML report of the same run; the tables fit 80 columns without cutting a digit."""

from __future__ import annotations

import contextlib
import io
import json
import re

import pandas as pd
import pytest
from report_helpers import html_tables
from rich.cells import cell_len
from rich.console import Console

import rollid.cli._common as common
from rollid.cli import run
from rollid.cli._common import print_results
from rollid.io import write_table
from rollid.model import RollModel
from rollid.numfmt import fmt
from rollid.report import PAPER_FIGURES
from rollid.schemas import validate_results
from rollid.testing import linear_drive

PLANT = RollModel(200.0, 12.0, 1.4)
ERROR_KEYS = ("t_from_s", "max_abs_e_phi_deg", "max_abs_e_phi_pct", "rms_e_phi_deg",
              "max_abs_e_phidot_deg_s")
CLI_LABELS = ("from t [s]", "max |e_φ| [deg]", "max |e_φ| [% of max |φ|]", "RMS e_φ [deg]",
              "max |e_φ̇| [deg/s]")
HTML_COLS = ("from [s]", "max |eφ| [deg]", "max |eφ| / max |φ| [%]", "RMS eφ [deg]",
             "max |eφ̇| [deg/s]")
CLI_GROUPS = {"roll angle used (final model)": "errors_final",
              "online estimate (causal, as the paper)": "errors",
              "online, fused with the roll rate": "errors_fused"}


@pytest.fixture(scope="module")
def run_once(tmp_path_factory):
    out = tmp_path_factory.mktemp("numbers")
    d = linear_drive(PLANT, fs=100.0, duration=60.0, oversample=4)
    path = out / "drive.csv"
    write_table(path, pd.DataFrame({"t": d.t, "ay": d.ay, "roll_rate": d.roll_rate,
                                    "roll_angle": d.roll_angle}),
                {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad"})
    return out, path


@pytest.fixture(scope="module")
def outputs(run_once):
    out, path = run_once
    buf = io.StringIO()
    width = common.out.width
    common.out.width = 160      # side by side, whatever COLUMNS the test runs under
    try:
        with contextlib.redirect_stdout(buf):
            code = run(["identify", str(path), "--json", str(out / "r.json"), "--report",
                        str(out / "rep")])
    finally:
        common.out.width = width
    assert code == 0
    doc = json.loads((out / "r.json").read_text())
    validate_results(doc)
    html = (out / "rep" / "index.html").read_text("utf-8")
    return doc["results"][0], buf.getvalue(), html


def _cli_rows(text: str) -> list[tuple[str, str, list[str]]]:
    """(group heading, label, cells) of every row of the printed error table."""
    rows, group = [], None
    for line in text.splitlines():
        if "│" not in line:
            continue
        cells = [c.strip() for c in line.strip("│ ").split("│")]
        if cells[0] in CLI_GROUPS:
            group = CLI_GROUPS[cells[0]]
            continue
        rows.append((group, cells[0], cells[1:]))
    return rows


def test_the_json_figures_are_the_cli_figures(outputs) -> None:
    data, text, _ = outputs
    rows = _cli_rows(text)
    names = list(data["methods"])
    seen = 0
    for group in ("errors_final", "errors", "errors_fused"):
        for key, label in zip(ERROR_KEYS, CLI_LABELS, strict=True):
            row = [c for g, lab, c in rows if g == group and lab == label]
            assert len(row) == 1, (group, label)
            for i, name in enumerate(names):
                want = fmt(data["methods"][name][group][key], key)
                assert row[0][i] == want, (group, key, name)
                seen += want != "-"
    for key, label in (("k1", "k1 [1/s²]"), ("k2", "k2 [1/s]"), ("k", "k [rad/m]"),
                       ("damping_ratio", "damping ratio ζ [-]")):
        row = [c for _, lab, c in rows if lab == label][0]
        assert row == [fmt(data["methods"][n][key], key) for n in names]
    assert seen >= 20


def test_the_json_figures_are_the_report_figures(outputs) -> None:
    data, _, html = outputs
    tabs = html_tables(html)
    head, body = tabs["errors"][0], tabs["errors"][1:]
    col = {h: i for i, h in enumerate(head)}
    labels = {"rls": "RLS (method 1)", "smo": "observer (method 2)",
              "oe": "output error (method 3)"}
    which = {"used": "errors_final", "online": "errors", "online, fused": "errors_fused"}
    checked = 0
    for row in body:
        name = next(n for n, lab in labels.items() if row[0] == lab)
        group = which[row[1].split(":")[0]]
        for key, hc in zip(ERROR_KEYS, HTML_COLS, strict=True):
            want = fmt(data["methods"][name][group][key], key, missing="—")
            assert row[col[hc]] == want, (name, group, key)
            checked += 1
    assert checked == len(labels) * 3 * 5
    models = {r[0]: r[1:] for r in tabs["models"][1:]}
    for key, label in (("k1", "k1 [1/s²]"), ("k2", "k2 [1/s]"), ("k", "k [rad/m]")):
        assert models[label] == [fmt(data["methods"][n][key], key) for n in labels]
    # the headline is the roll angle used, with the same figures
    for name in labels:
        e = data["methods"][name]["roll_angle_used"]["errors"]
        assert f"max |eφ| {fmt(e['max_abs_e_phi_deg'], 'max_abs_e_phi_deg')} deg" in \
            re.sub("<[^>]+>", "", html)


@pytest.mark.parametrize("paper", [None, PAPER_FIGURES])
def test_tables_fit_80_columns_without_cutting_digits(outputs, paper) -> None:
    data, _, _ = outputs
    buf = io.StringIO()
    print_results(data, paper=paper, console=Console(file=buf, width=80, highlight=False))
    text = buf.getvalue()
    # the tables (notes below them are soft-wrapped by the terminal)
    table_lines = [ln for ln in text.splitlines() if set(ln) & set("┃│┏┗└┡")]
    assert table_lines and max(cell_len(line) for line in table_lines) <= 80
    assert "…" not in text
    # stacked per method when too wide, but every figure still there, whole
    for name, m in data["methods"].items():
        for group in ("errors_final", "errors", "errors_fused"):
            for key in ERROR_KEYS:
                v = fmt(m[group][key], key)
                if v != "-":
                    assert re.search(rf"│\s+{re.escape(v)}\s+│", text), (name, group, key)
        assert fmt(m["k1"], "k1") in text
