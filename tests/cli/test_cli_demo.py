"""`rollid demo`: the paper's drive, both methods, beside the true model and the paper."""

from __future__ import annotations

import math
import re

from cli_helpers import read_one

ONLINE = "online estimate (causal, as the paper)"


def row(out: str, section: str, label: str) -> list[str]:
    """The cells of the row ``label`` in the printed table's group ``section``."""
    inside = False
    for line in out.splitlines():
        cells = [c.strip() for c in re.split(r"[│┃]", line)]
        cells = [c for c in cells if c != ""]
        if not cells:
            continue
        if cells[0] == section:
            inside = True
        elif inside and cells[0] == label:
            return cells[1:]
    raise AssertionError(f"no row {label!r} under {section!r} in the demo output")


def test_demo(cli, tmp_path):
    rep, j = tmp_path / "rep", tmp_path / "demo.json"
    code, out, err = cli("demo", "--report", rep, "--json", j)
    assert code == 0, err
    assert "true" in out and "RLS (method 1)" in out and "observer (method 2)" in out
    # the paper's figures sit in their own columns beside ours, in the online rows (not
    # just somewhere in the output: "0.08" would also match 0.0812)
    assert row(out, ONLINE, "max |e_φ| [deg]")[1::2] == ["0.08", "0.04"]
    assert row(out, ONLINE, "max |e_φ| [% of max |φ|]")[1::2] == ["4", "2"]
    assert row(out, ONLINE, "max |e_φ̇| [deg/s]")[1::2] == ["0.99", "0.42"]
    # ... with how they and ours were formed, so the comparison is like for like
    assert "after a settling time of the parameter identification algorithms" in out
    assert "error window: errors of the online estimates from each method's settle time" in out
    assert (rep / "index.html").exists()
    data = read_one(j)
    assert set(data["methods"]) == {"rls", "smo"}
    assert all("errors" in m for m in data["methods"].values())
    # ours are numbers, the same as the JSON's to the printed digits
    ours = [float(x) for x in row(out, ONLINE, "max |e_φ| [deg]")[0::2]]
    exact = [data["methods"][m]["errors"]["max_abs_e_phi_deg"] for m in ("rls", "smo")]
    for printed, value in zip(ours, exact, strict=True):
        assert math.isfinite(printed) and printed == float(f"{value:.3g}")
