"""`rollid demo`: the paper's drive, both methods, beside the true model and the paper."""

from __future__ import annotations

import json


def test_demo(cli, tmp_path):
    rep, j = tmp_path / "rep", tmp_path / "demo.json"
    code, out, err = cli("demo", "--report", rep, "--json", j)
    assert code == 0, err
    assert "true" in out and "RLS (method 1)" in out and "observer (method 2)" in out
    # the paper's figures are printed beside ours
    for fig in ("0.08", "0.04", "0.99", "0.42"):
        assert fig in out
    assert (rep / "index.html").exists()
    data = json.loads(j.read_text())
    assert set(data["methods"]) == {"rls", "smo"}
    assert all("errors" in m for m in data["methods"].values())
