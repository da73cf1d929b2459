"""Every bad input: exit status 2 and a one-line message naming file and channel, no traceback."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest


def _file(tmp_path, name, **cols):
    t = np.arange(1000) * 0.01
    data = {"t": t, "ay": 2 * np.sin(2 * np.pi * 0.5 * t), "roll_rate": 0.05 * np.cos(t)}
    data.update(cols)
    path = tmp_path / name
    pd.DataFrame({k: (v if not callable(v) else v(t)) for k, v in data.items()}).to_csv(
        path, index=False)
    return path


@pytest.mark.parametrize(("case", "expect"), [
    ("missing file", ["nope.csv", "file not found"]),
    ("unknown format", ["data.xyz", "unknown format"]),
    ("channel not found", ["ok.csv", "channel 'gyro'", "candidates", "'roll_rate'"]),
    ("unknown unit", ["ok.csv", "channel 'roll_rate'", "unknown unit 'furlong/s'"]),
    ("bad unit option", ["--unit wants ROLE=UNIT"]),
    ("too short", ["short.csv", "too short"]),
    ("constant signal", ["const.csv", "channel 'roll_rate'", "constant signal"]),
    ("no lateral excitation", ["flat.csv", "channel 'ay'", "no lateral excitation"]),
])
def test_bad_input_exit_2(cli, tmp_path, case, expect):
    if case == "missing file":
        args = [tmp_path / "nope.csv"]
    elif case == "unknown format":
        (tmp_path / "data.xyz").write_text("x")
        args = [tmp_path / "data.xyz"]
    elif case == "channel not found":
        args = [_file(tmp_path, "ok.csv"), "--roll-rate", "gyro"]
    elif case == "unknown unit":
        args = [_file(tmp_path, "ok.csv"), "--unit", "roll_rate=furlong/s"]
    elif case == "bad unit option":
        args = [_file(tmp_path, "ok.csv"), "--unit", "deg/s"]
    elif case == "too short":
        path = tmp_path / "short.csv"
        pd.DataFrame({"t": np.arange(10) * 0.01, "ay": np.arange(10.0),
                      "roll_rate": np.arange(10.0)}).to_csv(path, index=False)
        args = [path]
    elif case == "constant signal":
        args = [_file(tmp_path, "const.csv", roll_rate=lambda t: np.zeros_like(t))]
    else:
        args = [_file(tmp_path, "flat.csv", ay=lambda t: 0.001 * np.sin(t))]
    code, out, err = cli("identify", *args)
    assert code == 2
    assert "Traceback" not in err and "Traceback" not in out
    line = " ".join(err.split())
    for word in expect:
        assert word in line, (word, err)
    assert err.strip().startswith("error:")


def test_one_bad_file_among_good_ones_still_exits_2(cli, tmp_path, drive_file):
    code, out, err = cli("identify", drive_file, tmp_path / "missing.csv", "--method", "rls")
    assert code == 2
    assert "missing.csv: file not found" in err
    assert "k1 [1/s²]" in out                     # the good file was still identified


def test_real_entry_point_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "rollid", "identify", str(tmp_path / "x.mf4")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [f"error: {tmp_path / 'x.mf4'}: file not found"]


def test_usage_errors_end_cleanly(cli):
    code, out, err = cli()                      # no command: the help, not a traceback
    assert "Commands" in out + err and "Traceback" not in out + err
    code, out, err = cli("identify", "--no-such-option")
    assert code == 2 and "Traceback" not in out + err and "no-such-option" in out + err
    code, out, err = cli("identify", "x.csv", "--method", "kalman")
    assert code == 2 and "Traceback" not in out + err


def test_version(cli):
    from rollid import __version__

    code, out, err = cli("--version")
    assert code == 0 and out.strip() == f"rollid {__version__}"


def _broken_identifier(exc):
    def identify_record(*args, **kwargs):
        raise exc
    return lambda: identify_record


def test_bug_is_not_shown_as_the_users_mistake(cli, drive_file, monkeypatch, tmp_path):
    # A ValueError from inside the analysis is a bug in rollid: one line that says so and
    # where the traceback went, an exit status that is not the bad-input one.
    from rollid.cli import EXIT_BUG, EXIT_INPUT, _common

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.delenv("ROLLID_DEBUG", raising=False)
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", None)   # re-read TMPDIR
    monkeypatch.setattr(_common, "identifier",
                        _broken_identifier(ValueError("operands could not be broadcast")))
    code, out, err = cli("identify", drive_file)
    assert code == EXIT_BUG and EXIT_BUG != EXIT_INPUT
    assert "Traceback" not in err and "Traceback" not in out
    assert len(err.strip().splitlines()) == 1
    line = " ".join(err.split())
    assert line.startswith("internal error (a bug in rollid, not in your input): ValueError: "
                           "operands could not be broadcast")
    assert "ROLLID_DEBUG=1" in line
    saved = list(tmp_path.glob("rollid-traceback-*.txt"))
    assert len(saved) == 1 and str(saved[0]) in line
    text = saved[0].read_text()
    assert "Traceback" in text and "operands could not be broadcast" in text

    # with ROLLID_DEBUG=1 the traceback itself comes out (pytest sees the exception)
    monkeypatch.setenv("ROLLID_DEBUG", "1")
    with pytest.raises(ValueError, match="broadcast"):
        cli("identify", drive_file)


def test_input_error_from_the_analysis_is_the_users(cli, drive_file, monkeypatch):
    # The same place raising InputError (bad input the analysis rejects) stays exit 2.
    from rollid.cli import EXIT_INPUT, _common
    from rollid.record import InputError

    monkeypatch.delenv("ROLLID_DEBUG", raising=False)
    monkeypatch.setattr(_common, "identifier",
                        _broken_identifier(InputError("no lateral excitation", source="x.csv",
                                                      channel="ay")))
    code, _, err = cli("identify", drive_file)
    assert code == EXIT_INPUT
    assert err.strip().startswith("error:") and "no lateral excitation" in err
    assert "bug" not in err
