"""The command line's outputs: never over an input, atomic, interruptible, one-line errors.

Refusals are checked before any work (a refused run reads nothing: the tests give it an
input that could not even be read and still get the output refusal).  Signals are sent by
a real process to a real ``rollid`` subprocess held in the middle of writing.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rollid.io import write_table
from rollid.io.safe_write import TMP_PREFIX

SRC = str(Path(__file__).resolve().parents[2] / "src")


@pytest.fixture
def digest():
    return lambda path: hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _temps(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(f"{TMP_PREFIX}*"))


def _one_line_error(code, err, *words):
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for w in words:
        assert w in lines[0], (w, err)


def _drive(path: Path, n: int = 1500) -> Path:
    """A short drive the CLI identifies quickly, written by rollid (with its sidecar)."""
    t = np.arange(n) * 0.01
    table = pd.DataFrame({"t": t, "ay": 3 * np.sin(2 * np.pi * 0.4 * t) + np.sin(7 * t),
                          "roll_rate": 0.05 * np.cos(2 * np.pi * 0.4 * t) + 0.01 * np.cos(7 * t)})
    write_table(path, table, {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"})
    return path


@pytest.fixture
def files(tmp_path, digest):
    """An input drive (CSV + sidecar, and a Parquet copy) and a snapshot of every file."""
    csv = _drive(tmp_path / "in.csv")
    pq = tmp_path / "in.parquet"
    write_table(pq, pd.read_csv(csv), {})
    (tmp_path / "other.csv").write_text("t,ay\n0,1\n")    # someone else's measurement

    def snapshot():
        return {p.name: digest(p) for p in tmp_path.iterdir() if p.is_file()}
    return tmp_path, csv, pq, snapshot


FAST = ["--method", "rls", "--no-check"]


@pytest.mark.parametrize(("args", "words"), [
    (["in.csv", "--series", "in.csv"], ["in.csv: would overwrite the input in.csv"]),
    (["in.csv", "--json", "in.csv"], ["would overwrite the input in.csv"]),
    (["in.parquet", "--series", "in.parquet"], ["would overwrite the input in.parquet"]),
    (["in.csv", "--json", "in.csv.meta.json"], ["the sidecar of the input in.csv"]),
    (["in.csv", "--series", "out.csv", "--json", "out.csv.meta.json"],
     ["out.csv.meta.json: given for two outputs"]),
    (["in.csv", "--series", "s.csv", "--json", "s.csv"], ["s.csv: given for two outputs"]),
    (["in.csv", "--series", "link.csv"], ["link.csv: would overwrite the input", "a link to"]),
    (["in.csv", "--json", "sidelink.json"], ["sidelink.json", "the sidecar of the input"]),
    (["in.csv", "--series", "other.csv"], ["other.csv: exists and was not written by rollid",
                                           "--force"]),
    (["in.csv", "--json", "other.csv"], ["other.csv: exists and was not written by rollid"]),
    (["in.csv", "--report", "."], ["the folder holds files rollid did not write", "in.csv"]),
    (["in.csv", "--report", "rep", "--json", "rep/r.json"], ["inside the report folder rep"]),
    (["in.csv", "--report", "in.csv"], ["in.csv: exists and is not a folder"]),
    (["in.csv", "--json", "."], ["is a folder"]),
    (["in.csv", "--series", "in.csv/x.csv"], ["is not a folder"]),
])
def test_identify_refuses_before_reading(cli, files, monkeypatch, args, words):
    tmp_path, *_, snapshot = files
    (tmp_path / "link.csv").symlink_to(tmp_path / "in.csv")
    (tmp_path / "sidelink.json").symlink_to(tmp_path / "in.csv.meta.json")
    monkeypatch.chdir(tmp_path)
    before = snapshot()

    def no_reading(*a, **k):
        raise AssertionError("read before the outputs were checked")
    monkeypatch.setattr("rollid.io.read_records", no_reading)
    code, out, err = cli("identify", *args, *FAST)
    _one_line_error(code, err, *words)
    assert snapshot() == before
    assert not (tmp_path / "rep").exists() and _temps(tmp_path) == []


def test_force_replaces_a_foreign_file_but_never_an_input(cli, files, monkeypatch):
    tmp_path, csv, _, snapshot = files
    monkeypatch.chdir(tmp_path)
    code, _, err = cli("identify", "in.csv", "--series", "in.csv", "--force", *FAST)
    _one_line_error(code, err, "would overwrite the input")
    code, out, err = cli("identify", "in.csv", "--series", "other.csv", "--force", *FAST)
    assert code == 0, err
    assert "roll_angle_rls" in (tmp_path / "other.csv").read_text().splitlines()[0]
    assert "wrote other.csv" in out


def test_rerun_over_a_good_result_replaces_it(cli, files, monkeypatch, digest):
    tmp_path, *_ = files
    monkeypatch.chdir(tmp_path)
    args = ["in.csv", "--series", "s.csv.gz", "--json", "r.json", *FAST]
    assert cli("identify", *args)[0] == 0
    first = {p: os.stat(tmp_path / p).st_ino for p in ("r.json", "s.csv.gz")}
    code, out, err = cli("identify", *args, "--forgetting", "constant", "--lambda", "0.98")
    assert code == 0, err
    # replaced (a new file moved into place), and what replaced it is the new result
    assert all(os.stat(tmp_path / p).st_ino != ino for p, ino in first.items())
    assert "rls" in json.loads((tmp_path / "r.json").read_text())["results"][0]["methods"]
    assert _temps(tmp_path) == []


def test_simulate_refuses_its_inputs_and_foreign_files(cli, tmp_path, monkeypatch, digest):
    monkeypatch.chdir(tmp_path)
    steer = tmp_path / "steer.csv"
    steer.write_text("t,steer_deg\n0,0\n1,10\n2,0\n")
    (tmp_path / "mine.csv").write_text("a\n1\n")
    before = {p.name: digest(p) for p in tmp_path.iterdir()}
    for args, words in ((["--manoeuvre", "steer.csv", "--out", "steer.csv"],
                         ["would overwrite the input steer.csv"]),
                        (["--manoeuvre", "steer.csv", "--out", "steer.csv.meta.json"],
                         ["the sidecar of the input steer.csv"]),
                        (["--out", "mine.csv"], ["mine.csv: exists and was not written by "
                                                 "rollid"]),
                        (["--out", "x.xyz"], ["cannot write this format"])):
        code, _, err = cli("simulate", *args, "--duration", "2")
        _one_line_error(code, err, *words)
    assert {p.name: digest(p) for p in tmp_path.iterdir()} == before


def test_numbered_series_of_several_files_checked_before_reading(cli, files, monkeypatch):
    tmp_path, *_, snapshot = files
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.2.csv").write_text("mine\n")       # the second file's series name
    before = snapshot()
    monkeypatch.setattr("rollid.io.read_records", lambda *a, **k: 1 / 0)
    code, _, err = cli("identify", "in.csv", "in.parquet", "--series", "s.csv", *FAST)
    _one_line_error(code, err, "s.2.csv: exists and was not written by rollid")
    assert snapshot() == before


def test_demo_checks_its_outputs_before_simulating(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    monkeypatch.setattr("rollid.cli.demo.demo_drive", lambda *a, **k: 1 / 0)
    code, _, err = cli("demo", "--report", ".")
    _one_line_error(code, err, "the folder holds files rollid did not write (notes.txt)")
    code, _, err = cli("demo", "--no-report", "--json", "notes.txt")
    _one_line_error(code, err, "notes.txt: exists and was not written by rollid")
    assert sorted(os.listdir(tmp_path)) == ["notes.txt"]


def test_write_errors_one_line_exit_2(cli, files, monkeypatch):
    tmp_path, *_ = files
    monkeypatch.chdir(tmp_path)
    import pyarrow.parquet as pq

    def full(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(pq, "write_table", full)
    monkeypatch.setattr(pq.ParquetWriter, "write_table", full)   # series: block by block
    code, out, err = cli("identify", "in.csv", "--series", "new/s.parquet", *FAST)
    _one_line_error(code, err, "new/s.parquet: cannot write (no space left on device)")
    assert not (tmp_path / "new" / "s.parquet").exists() and _temps(tmp_path) == []


def test_read_only_folder_refused_before_the_work(cli, files, monkeypatch):
    tmp_path, *_ = files
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() == 0:
        if subprocess.run(["chattr", "+i", str(ro)], capture_output=True).returncode:
            pytest.skip("root without chattr +i: no read-only folder to test with")
    else:
        ro.chmod(0o555)
    try:
        monkeypatch.setattr("rollid.io.read_records", lambda *a, **k: 1 / 0)
        code, _, err = cli("identify", tmp_path / "in.csv", "--json", ro / "r.json")
        _one_line_error(code, err, "r.json: cannot write into", "ro")
    finally:
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(ro)], check=True)
        else:
            ro.chmod(0o755)


def test_file_supplied_names_reach_the_terminal_escaped(cli, tmp_path):
    # a channel name with a terminal escape sequence and rich markup, in a path with both
    name = "[bold]ay\x1b]0;pwned\x07\x1b[31m"
    folder = tmp_path / "x\x1b[2J[red]$y$"
    folder.mkdir()
    path = folder / "d.csv"
    t = np.arange(1500) * 0.01
    pd.DataFrame({"t": t, name: 3 * np.sin(2 * np.pi * 0.4 * t),
                  "roll_rate": 0.05 * np.cos(2 * np.pi * 0.4 * t)}).to_csv(path, index=False)
    code, out, err = cli("identify", path, "--ay", name, "--json", folder / "r.json", *FAST)
    assert code == 0, err
    assert "\x1b" not in out + err and "\x07" not in out + err
    assert "[bold]ay\\x1b]0;pwned\\x07\\x1b[31m" in out      # shown, literally, escaped
    assert "[red]$y$" in out and "wrote " in out
    code, out, err = cli("identify", path, "--roll-rate", name, *FAST)
    assert "\x1b" not in out + err
    code, out, err = cli("identify", path, "--ay", name, "--roll-rate", "nope[bold]\x1b[0m")
    _one_line_error(code, err, "nope[bold]\\x1b[0m")
    code, out, err = cli("identify", path, "--method", "x\x1b[2J")    # click's usage error
    assert code == 2 and "\x1b" not in err and "x\\x1b[2J" in err


# -- signals: a real process interrupts a real rollid mid-write -----------------------------

# Runs rollid with the format writer (or the report's PNG step) held half-way: it writes
# part of the temporary file, says so on stderr and waits to be signalled.
DRIVER = textwrap.dedent("""
    import sys, time
    hold = sys.argv[1]
    def pause(what):
        print("HOLDING", what, file=sys.stderr, flush=True)
        time.sleep(120)
    if hold == "csv":
        import pandas as pd
        orig = pd.DataFrame.to_csv
        def to_csv(self, path, *a, **k):
            if "rollid-tmp" in str(path):
                orig(self.iloc[: len(self) // 2], path, *a, **k)
                pause(path)
            return orig(self, path, *a, **k)
        pd.DataFrame.to_csv = to_csv
    elif hold == "report":
        from rollid.report import html
        orig_png, n = html._png_bytes, []
        def png(fig):
            n.append(1)
            if len(n) == 3:
                pause("report")
            return orig_png(fig)
        html._png_bytes = png
    elif hold == "work":
        import rollid.io
        def read(*a, **k):
            pause("reading")
        rollid.io.read_records = read
    from rollid.cli import main
    main(sys.argv[2:])
""")


def _interrupt(tmp_path: Path, hold: str, sig: int, *args: str) -> tuple[int, str]:
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, hold, *args], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stderr.readline()
        assert line.startswith("HOLDING"), line + proc.stderr.read()
        if hold != "work":
            assert _temps(tmp_path), "no temporary while writing"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


ARGS = ["identify", "in.csv", "--series", "s.csv", "--report", "rep", *FAST]


@pytest.fixture(scope="module")
def good_result(tmp_path_factory):
    """A folder with an input and a good earlier result of ``ARGS`` (made once)."""
    from rollid.cli import run

    folder = tmp_path_factory.mktemp("good")
    _drive(folder / "in.csv")
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        assert run(ARGS) == 0
    finally:
        os.chdir(cwd)
    return folder


@pytest.mark.parametrize(("hold", "sig", "code"), [
    ("csv", signal.SIGINT, 130),
    ("report", signal.SIGTERM, 143),
    ("work", signal.SIGINT, 130),
])
def test_interrupted_run_keeps_the_previous_good_output(good_result, tmp_path, digest,
                                                        hold, sig, code):
    import shutil

    shutil.copytree(good_result, tmp_path, dirs_exist_ok=True)
    before = {str(p.relative_to(tmp_path)): digest(p) for p in tmp_path.rglob("*")
              if p.is_file()}
    rc, err = _interrupt(tmp_path, hold, sig, *ARGS)
    assert rc == code, err
    assert err.strip() == "interrupted"
    after = {str(p.relative_to(tmp_path)): digest(p) for p in tmp_path.rglob("*")
             if p.is_file()}
    assert after == before
    assert _temps(tmp_path) == []
