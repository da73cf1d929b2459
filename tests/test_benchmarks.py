"""Every benchmark answers ``--help`` and writes nothing unless given ``--write``."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
DOCS = BENCH.parent / "docs"
SCRIPTS = sorted(p for p in BENCH.glob("*.py") if not p.name.startswith("_"))


def _docs_state() -> dict[str, float]:
    return {p.name: p.stat().st_mtime_ns for p in DOCS.glob("*.md")}


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_help_only_helps(script: Path, monkeypatch, capsys) -> None:
    src = script.read_text(encoding="utf-8")
    # without a parser, --help would run the benchmark and overwrite its table: refuse early
    assert "parser(" in src or "ArgumentParser(" in src, f"{script.name} has no argparse"
    before = _docs_state()
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    monkeypatch.syspath_prepend(str(BENCH))
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(script), run_name="__main__")
    assert exc.value.code in (0, None)
    assert "usage:" in capsys.readouterr().out
    assert _docs_state() == before, f"{script.name} --help changed docs/"


def test_write_flag_is_needed(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.syspath_prepend(str(BENCH))
    import _bench

    out = tmp_path / "table.md"
    args = _bench.parser("x", "benchmarks-x.md").parse_args(["--out", str(out)])
    _bench.write(args, "table\n")
    assert not out.exists()
    args = _bench.parser("x", "benchmarks-x.md").parse_args(["--write", "--out", str(out)])
    _bench.write(args, "table\n")
    assert out.read_text() == "table\n"
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left behind


def test_scripts_shadow_no_module() -> None:
    # `python benchmarks/x.py` puts benchmarks/ first on sys.path: a script named like a
    # module that a library tries to import (coverage.py did, for numba) replaces it; import
    # what the benchmarks use, as a script would, in a fresh interpreter
    import subprocess

    code = ("import sys; sys.path.insert(0, sys.argv[1]); import numba, scipy.signal, "
            "scipy.optimize, pandas, pyarrow.parquet, matplotlib.pyplot, dask.distributed, "
            "rollid, rollid.identify, rollid.sim, rollid.batch")
    run = subprocess.run([sys.executable, "-c", code, str(BENCH)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
