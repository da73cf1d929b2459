"""Outputs never replace inputs, are written atomically, and fail with one clear error.

Library level (``rollid.io.safe_write``, the writers, the report folder); the command
line's side of the same rules is in ``tests/cli/test_cli_outputs.py``.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rollid.io import write_results, write_table
from rollid.io.safe_write import (
    MANIFEST,
    TMP_PREFIX,
    AtomicWrite,
    OutputError,
    check_outputs,
    is_rollid_file,
    sidecar,
    table_outputs,
    write_text,
)

UNITS = {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"}


def _table(n: int = 200) -> pd.DataFrame:
    t = np.arange(n) * 0.01
    return pd.DataFrame({"t": t, "ay": np.sin(t), "roll_rate": 0.1 * np.cos(t)})


def _temps(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(f"{TMP_PREFIX}*"))


@pytest.fixture
def measured(tmp_path, digest):
    """An input written by rollid (so it *is* rollid's file) with its sidecar, plus its
    digest: outputs must be refused even over rollid's own files when they are inputs."""
    path = tmp_path / "in.csv"
    write_table(path, _table(), UNITS, {"what": "input"})
    return path, {p: digest(p) for p in (path, sidecar(path))}


# -- refusals before any work ---------------------------------------------------------------

@pytest.mark.parametrize(("case", "words"), [
    ("the input itself", ["in.csv", "would overwrite the input", "never replace inputs"]),
    ("the input's sidecar", ["in.csv.meta.json", "the sidecar of the input"]),
    ("a symlink to the input", ["link.csv", "a link to", "would overwrite the input"]),
    ("a hard link to the input", ["hard.csv", "hard link", "would overwrite the input"]),
    ("the input by another spelling", ["would overwrite the input"]),
])
def test_an_output_never_replaces_an_input(tmp_path, measured, digest, case, words):
    path, before = measured
    if case == "the input itself":
        out = path
    elif case == "the input's sidecar":
        out = sidecar(path)
    elif case == "a symlink to the input":
        out = tmp_path / "link.csv"
        out.symlink_to(path)
    elif case == "a hard link to the input":
        out = tmp_path / "hard.csv"
        os.link(path, out)
    else:
        (tmp_path / "sub").mkdir()
        out = tmp_path / "sub" / ".." / "in.csv"
    for force in (False, True):   # --force never lets an output replace an input
        with pytest.raises(OutputError) as info:
            check_outputs([path], [out], force=force)
        for w in words:
            assert w in str(info.value)
    assert {p: digest(p) for p in before} == before


def test_parquet_input_and_its_sidecar_are_protected(tmp_path):
    path = tmp_path / "in.parquet"
    write_table(path, _table(), UNITS)
    for out in (path, sidecar(path), tmp_path / "in.parquet.info"):
        with pytest.raises(OutputError, match="would overwrite"):
            check_outputs([path], table_outputs(out) if out == path else [out])


def test_two_outputs_of_one_run_must_differ(tmp_path):
    a = tmp_path / "s.csv"
    with pytest.raises(OutputError, match="given for two outputs"):
        check_outputs([], [a, *table_outputs(a)])
    with pytest.raises(OutputError, match=r"the sidecar of .*s\.csv"):
        check_outputs([], [sidecar(a), *table_outputs(a)])
    link = tmp_path / "l.json"
    link.symlink_to(tmp_path / "r.json")
    with pytest.raises(OutputError, match="given for two outputs .*a link to"):
        check_outputs([], [tmp_path / "r.json", link])


def test_someone_elses_file_needs_force(tmp_path, digest):
    other = tmp_path / "other.csv"
    other.write_text("x,y\n1,2\n")
    before = digest(other)
    for out in ([other], table_outputs(other)):
        with pytest.raises(OutputError, match="not written by rollid.*--force"):
            check_outputs([], out)
    check_outputs([], table_outputs(other), force=True)
    write_table(other, _table(), UNITS)          # what --force then does: replace it
    assert digest(other) != before and is_rollid_file(other)


def test_rollid_recognises_its_own_files_and_nothing_else(tmp_path, measured):
    path, _ = measured
    assert is_rollid_file(path) and is_rollid_file(sidecar(path))
    check_outputs([], table_outputs(path))       # a rerun may replace its own output
    # the same name, but the content changed since rollid wrote it: not rollid's any more
    with open(path, "a") as fh:
        fh.write("0,0,0\n")
    assert not is_rollid_file(path)
    with pytest.raises(OutputError, match="not written by rollid"):
        check_outputs([], [path])
    js = tmp_path / "r.json"
    js.write_text('{"rollid_version": "0.1.0", "results": []}\n')
    assert is_rollid_file(js)
    js.write_text('{"name": "my notes"}\n')
    assert not is_rollid_file(js)
    fake = tmp_path / "x.csv"
    fake.write_text("a\n1\n")
    sidecar(fake).write_text('{"units": {}}')    # a sidecar without rollid's mark
    assert not is_rollid_file(fake) and not is_rollid_file(sidecar(fake))


@pytest.mark.parametrize("case", ["folder", "device", "parent is a file"])
def test_paths_that_cannot_be_files(tmp_path, case):
    if case == "folder":
        out, words = tmp_path, "is a folder"
    elif case == "device":
        out, words = Path(os.devnull), "not a regular file"
    elif case == "parent is a file":
        (tmp_path / "f").write_text("")
        out, words = tmp_path / "f" / "x.json", "is not a folder"
    with pytest.raises(OutputError, match=words):
        check_outputs([], [out], force=True)


def test_missing_parents_are_created_at_write_time_only(tmp_path):
    out = tmp_path / "a" / "b" / "r.json"
    check_outputs([], [out])
    assert not (tmp_path / "a").exists()         # the check does no work
    write_text(out, "{}")
    assert out.read_text() == "{}"


@pytest.fixture
def read_only(tmp_path):
    """A folder nobody (root included) can create files in: chmod, or chattr +i as root."""
    folder = tmp_path / "ro"
    folder.mkdir()
    (folder / "old.json").write_text('{"rollid_version": "0"}\n')
    if os.geteuid() != 0:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
        return
    if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
        pytest.skip("running as root where chattr +i is not available: no read-only folder")
    try:
        yield folder
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)


def test_read_only_folder_refused_before_and_at_write_time(read_only):
    out = read_only / "old.json"
    with pytest.raises(OutputError, match=r"old\.json: cannot write into .*ro"):
        check_outputs([], [out])
    with pytest.raises(OutputError, match=r"old\.json: cannot write") as info:
        write_text(out, "{}")
    assert "\n" not in str(info.value)
    assert out.read_text() == '{"rollid_version": "0"}\n'
    assert _temps(read_only) == []


# -- atomic writes and write errors ---------------------------------------------------------

@pytest.mark.parametrize("name", ["s.csv", "s.csv.gz", "s.parquet", "s.mf4"])
def test_disk_full_leaves_the_previous_output_and_no_temporaries(tmp_path, monkeypatch,
                                                                 digest, name):
    path = tmp_path / name
    write_table(path, _table(), UNITS, {"run": 1})
    before = {p: digest(p) for p in table_outputs(path)}

    # The format's own writer fills part of the temporary file, then the disk is full.
    def partial_then_full(target):
        if isinstance(target, str | Path):
            Path(target).write_bytes(b"half a file")
        else:
            target.write("half a file")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    import pyarrow.parquet as pq
    from asammdf import MDF
    monkeypatch.setattr(pd.DataFrame, "to_csv", lambda self, p, *a, **k: partial_then_full(p))
    monkeypatch.setattr(pq, "write_table", lambda tab, p, *a, **k: partial_then_full(p))
    # Parquet is written a block of rows at a time (io.writers.BLOCK_ROWS)
    monkeypatch.setattr(pq.ParquetWriter, "write_table",
                        lambda self, tab, *a, **k: partial_then_full(self._rollid_path))
    real_init = pq.ParquetWriter.__init__

    def init(self, where, *a, **k):
        self._rollid_path = where
        real_init(self, where, *a, **k)
    monkeypatch.setattr(pq.ParquetWriter, "__init__", init)
    monkeypatch.setattr(MDF, "save", lambda self, p, *a, **k: partial_then_full(p))
    with pytest.raises(OutputError) as info:
        write_table(path, _table(300), UNITS, {"run": 2})
    msg = str(info.value)
    assert msg == f"{path}: cannot write (no space left on device)"
    assert TMP_PREFIX not in msg
    assert {p: digest(p) for p in before} == before
    assert _temps(tmp_path) == []


def test_disk_full_in_the_sidecar_keeps_both_old_files(tmp_path, monkeypatch, digest):
    path = tmp_path / "s.csv"
    write_table(path, _table(), UNITS)
    before = {p: digest(p) for p in table_outputs(path)}
    real_write_text = Path.write_text

    def full(self, text, *a, **k):
        if self.name.endswith(".meta.json"):
            real_write_text(self, text[:10], *a, **k)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write_text(self, text, *a, **k)

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OutputError, match=r"s\.csv\.meta\.json: cannot write \(no space"):
        write_table(path, _table(300), UNITS)
    assert {p: digest(p) for p in before} == before
    assert _temps(tmp_path) == []


def test_an_exception_while_writing_removes_every_temporary(tmp_path):
    (tmp_path / "a.txt").write_text("old a")
    with pytest.raises(KeyboardInterrupt):
        with AtomicWrite() as tx:
            tx.file(tmp_path / "a.txt").write_text("new a")
            tx.file(tmp_path / "b.txt").write_text("new b")
            (tx.folder(tmp_path / "rep") / "index.html").write_text("x")
            raise KeyboardInterrupt
    assert (tmp_path / "a.txt").read_text() == "old a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_written_through_a_symlink_and_permissions_follow_the_umask(tmp_path):
    real = tmp_path / "real.json"
    real.write_text('{"rollid_version": "0"}')
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_text(link, '{"rollid_version": "1"}')
    assert link.is_symlink() and real.read_text() == '{"rollid_version": "1"}'
    umask = os.umask(0)
    os.umask(umask)
    assert real.stat().st_mode & 0o777 == 0o666 & ~umask


def test_json_results_atomic_and_marked(tmp_path):
    from rollid.identify import identify_record
    from rollid.record import Record

    t = np.arange(3000) * 0.01
    rec = Record(t=t, ay=2 * np.sin(2 * np.pi * 0.3 * t), roll_rate=0.05 * np.cos(t),
                 source="mem")
    ident = identify_record(rec, methods=("rls",), check=False)
    out = tmp_path / "r.json"
    write_results(ident, out)
    assert is_rollid_file(out) and json.loads(out.read_text())["rollid_version"]
    assert _temps(tmp_path) == []


# -- the report folder ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_ident():
    from rollid.identify import identify_record
    from rollid.model import RollModel
    from rollid.record import Record
    from rollid.testing import linear_drive

    d = linear_drive(RollModel(200.0, 12.0, 1.4), fs=50.0, duration=20.0, oversample=2)
    rec = Record(t=d.t, ay=d.ay, roll_rate=d.roll_rate, roll_angle=d.roll_angle, source="mem")
    return identify_record(rec, methods=("rls",), check=False)


@pytest.fixture
def fast_report(monkeypatch):
    """write_report with stand-in figures and page: these tests are about its files (the
    real figures and page are tested in tests/report)."""
    from rollid.report import FIGURE_KEYS, html

    monkeypatch.setattr(html, "estimate_frf", lambda rec: None)
    monkeypatch.setattr(html, "figures", lambda *a, **k: {key: key for key in FIGURE_KEYS})
    monkeypatch.setattr(html, "_png_bytes", lambda fig: f"png of {fig}".encode())
    monkeypatch.setattr(html, "render_html", lambda *a, **k: "<html></html>")
    return html


def test_report_folder_is_rollids_and_replaced_whole(tmp_path, small_ident, fast_report):
    from rollid.report import report_files, write_report

    rep = tmp_path / "rep"
    write_report(small_ident, rep)
    assert sorted(os.listdir(rep)) == sorted(report_files())
    manifest = json.loads((rep / MANIFEST).read_text())
    assert manifest["written_by"].startswith("rollid")
    # an old rollid file the new report does not write (a stale figure) goes on a rerun
    (rep / "old_figure.png").write_bytes(b"png")
    manifest["files"].append("old_figure.png")
    (rep / MANIFEST).write_text(json.dumps(manifest))
    write_report(small_ident, rep)
    assert sorted(os.listdir(rep)) == sorted(report_files())
    assert _temps(tmp_path) == []


def test_report_folder_with_other_files_needs_force_and_keeps_them(tmp_path, small_ident,
                                                                  fast_report):
    from rollid.report import report_files, write_report

    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"rep: the folder holds files rollid did not write "
                                          r"\(notes\.txt\)"):
        write_report(small_ident, rep)
    assert sorted(os.listdir(rep)) == ["notes.txt"]
    write_report(small_ident, rep, force=True)
    write_report(small_ident, rep, force=True)   # rerun: still beside them, none deleted
    assert sorted(os.listdir(rep)) == sorted([*report_files(), "notes.txt"])
    assert (rep / "notes.txt").read_text() == "mine"
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="not a folder"):
        write_report(small_ident, tmp_path / "file")


def test_report_write_error_keeps_the_old_report(tmp_path, small_ident, monkeypatch, digest,
                                                 fast_report):
    from rollid.report import html, write_report

    rep = tmp_path / "rep"
    write_report(small_ident, rep)
    before = {p.name: digest(p) for p in rep.iterdir()}
    calls = []

    def full(fig):
        calls.append(fig)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return b"png"

    monkeypatch.setattr(html, "_png_bytes", full)
    with pytest.raises(OutputError, match=r"rep: cannot write \(no space left on device\)"):
        write_report(small_ident, rep)
    assert {p.name: digest(p) for p in rep.iterdir()} == before
    assert _temps(tmp_path) == []


def test_dollar_and_braces_in_the_source_do_not_break_the_figures(small_ident):
    import io

    from rollid.report.figures import signals_figure
    from rollid.result import Identification

    rec = small_ident.record
    for source in ("/data/$x^2$ run.csv", "/d/$" + "{" * 1200 + "a" + "}" * 1200 + "$.csv",
                   "/d/$\\frac{$.csv"):
        fig = signals_figure(Identification(rec.replace(source=source), small_ident.methods))
        fig.savefig(io.BytesIO(), format="png", dpi=30)       # draws the title
        assert source in fig.get_suptitle()
