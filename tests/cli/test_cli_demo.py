"""`rollid demo`: the paper's drive, both methods, beside the true model and the paper."""

from __future__ import annotations

from cli_helpers import read_one


def test_demo(cli, tmp_path):
    rep, j = tmp_path / "rep", tmp_path / "demo.json"
    code, out, err = cli("demo", "--report", rep, "--json", j)
    assert code == 0, err
    assert "true" in out and "RLS (method 1)" in out and "observer (method 2)" in out
    # the paper's figures are printed beside ours
    for fig in ("0.08", "0.04", "0.99", "0.42"):
        assert fig in out
    # ... with how they and ours were formed, so the comparison is like for like
    assert "after a settling time of the parameter identification algorithms" in out
    assert "error window: errors of the online estimates from each method's settle time" in out
    assert (rep / "index.html").exists()
    data = read_one(j)
    assert set(data["methods"]) == {"rls", "smo"}
    assert all("errors" in m for m in data["methods"].values())
