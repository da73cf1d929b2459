"""`rollid simulate` end to end: files, units, metadata, exit status on bad input."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from rollid.cli import run


def test_writes_csv_with_units_and_metadata(tmp_path, capsys):
    out = tmp_path / "drive.csv"
    rc = run(["simulate", "--vehicle", "compact_car", "--manoeuvre", "step", "--speed", "60",
              "--fs", "50", "--sensor", "ins", "--seed", "3", "--ay-target", "3", "--out",
              str(out)])
    assert rc == 0
    df = pd.read_csv(out)
    assert "ay [m/s^2]" in df.columns and "roll_rate [rad/s]" in df.columns
    assert df["t [s]"].diff().iloc[1:].round(9).eq(0.02).all()
    meta = json.loads((tmp_path / "drive.csv.meta.json").read_text())
    text = json.dumps(meta)
    for word in ("compact_car", "step", "ins", "J_xs", "equivalent"):
        assert word in text
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("suffix", [".csv.gz", ".parquet", ".mf4"])
def test_other_formats_read_back(tmp_path, suffix):
    from rollid.io import read_record

    out = tmp_path / f"drive{suffix}"
    rc = run(["simulate", "--manoeuvre", "sine", "--duration", "4", "--sensor", "ideal",
              "--out", str(out)])
    assert rc == 0
    rec = read_record(out)
    assert rec.n == 401 and rec.fs == pytest.approx(100.0)
    assert abs(rec.ay).max() > 1.0


def test_user_steering_file(tmp_path):
    steer = tmp_path / "steer.csv"
    steer.write_text("t,steer_deg\n0,0\n1,0\n2,30\n5,30\n")
    out = tmp_path / "drive.parquet"
    assert run(["simulate", "--manoeuvre", str(steer), "--sensor", "ideal", "--out",
                str(out)]) == 0
    df = pd.read_parquet(out)
    assert df["steer"].iloc[-1] == pytest.approx(30 * 3.141592653589793 / 180)


@pytest.mark.parametrize("args, match", [
    (["--vehicle", "tractor"], "unknown vehicle"),
    (["--speed", "-5"], "speed_kmh"),
    (["--sensor", "cheap"], "unknown sensor preset"),
    (["--manoeuvre", "slalom"], "unknown manoeuvre"),
])
def test_bad_input_exits_2_without_traceback(tmp_path, capsys, args, match):
    rc = run(["simulate", *args, "--out", str(tmp_path / "x.csv")])
    assert rc == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
