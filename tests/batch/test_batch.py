"""rollid batch on a real LocalCluster (two worker processes): formats, a broken file, a
drive without lateral excitation, segments, the channel map, resume, the schema."""

from __future__ import annotations

import os
import pickle
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rollid import batch
from rollid.cli import run
from rollid.cli.batch import per_file_options

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fleet(drives, client, tmp_path_factory):
    """The whole folder through run_batch on the cluster, written to Parquet."""
    root, _ = drives
    out = tmp_path_factory.mktemp("out") / "results.parquet"
    files = batch.expand_paths([root], exclude=[out, root / "channels.csv"])
    per = per_file_options(files, root / "channels.csv")
    table, summary = batch.run_batch(files, {"methods": ("rls", "smo")}, client=client,
                                     per_file=per, out=out)
    return root, files, per, out, table, summary


def _rows(table, name):
    return table[table["file"].str.endswith(name)]


def test_every_file_one_task_and_its_rows(fleet, drives):
    root, files, _, out, table, summary = fleet
    _, what = drives
    assert sorted(os.path.relpath(f, root) for f in files) == sorted(what)   # no sidecars
    assert summary.files == len(what) and summary.skipped == 0
    assert summary.ok == sum(v == "ok" for v in what.values())
    assert summary.failed == sum(v == "error" for v in what.values())
    assert summary.samples > 0 and summary.seconds > 0
    for name, status in what.items():
        rows = _rows(table, name)
        assert set(rows["status"]) == {status}, name
        if status == "ok":
            assert sorted(rows["method"]) == sorted(["rls", "smo"] * rows["segment"].nunique())
    # the gap splits one drive into two segments, identified in the same task
    gap = _rows(table, "2024-03-20_gap.csv")
    assert sorted(gap["segment"].unique()) == [0, 1]
    assert (gap["segments"] == 2).all() and gap["elapsed_s"].nunique() == 1
    assert set(gap["format"]) == {"csv"}
    assert set(_rows(table, ".mf4")["format"]) == {"mdf"}


def test_broken_and_unexcited_files_are_one_error_row(fleet):
    table = fleet[4]
    for name, words in (("broken.csv", "broken.csv"),
                        ("flat.csv", "no lateral excitation")):
        rows = _rows(table, name)
        assert len(rows) == 1, name
        r = rows.iloc[0]
        assert r["status"] == "error" and r["error_type"] == "InputError"
        assert words in r["error"] and "\n" not in r["error"]
        assert pd.isna(r["method"]) and pd.isna(r["k1"])


def test_values_match_the_plants_and_a_local_run(fleet, cars):
    CAR_A, CAR_B = cars
    root, _, per, _, table, _ = fleet
    for name, truth in (("2024-03-01_a.csv", CAR_A), ("2024-03-15_c.mf4", CAR_A),
                        ("carB/drive1.csv", CAR_B)):
        rls = _rows(table, name).query("method == 'rls'").iloc[0]
        assert rls["verdict"] == "dynamic" and rls["model_used"] == "dynamic"
        assert rls["k1"] == pytest.approx(truth.k1, rel=0.03)
        assert rls["f_n_Hz"] == pytest.approx(truth.natural_frequency_hz, rel=0.02)
        assert rls["roll_gradient_used_deg_per_g"] == pytest.approx(
            truth.roll_gradient_deg_per_g, rel=0.03)
        assert np.isfinite(rls["rms_e_phi_deg"]) and rls["reference_roll_angle"]
    # the cluster's numbers are map_file's in this process, to the bit
    path = str(next(p for p in per if p.endswith("drive1.csv")))
    local = batch.map_file(path, methods=("rls", "smo"), **per[path])
    remote = table[table["file"] == path].reset_index(drop=True)
    cols = [c for c in batch.COLUMNS if c != "elapsed_s"]
    pd.testing.assert_frame_equal(local[cols], remote[cols])
    assert set(remote["vehicle"]) == {"B"}


def test_results_schema(fleet):
    out, table = fleet[3], fleet[4]
    back = batch.read_table(out)
    assert list(back.columns) == [*batch.COLUMNS, "vehicle"]
    for c in batch.SCHEMA:
        assert str(back[c.name].dtype) == str(table[c.name].dtype), c.name
        assert pd.api.types.pandas_dtype(c.dtype) == back[c.name].dtype, c.name
    import pyarrow.parquet as pq

    schema = pq.read_schema(out)
    assert schema.field("k1").metadata == {b"unit": b"1/s^2"}
    assert schema.field("t_start").metadata == {b"unit": b"s"}
    # CSV on request, read back with the same dtypes and values
    csv = out.with_suffix(".csv")
    batch.write_table_atomic(table, csv)
    again = batch.read_table(csv)
    pd.testing.assert_frame_equal(again, back, check_exact=False, rtol=1e-12)
    # docs/batch.md documents every column with its unit
    doc = (REPO / "docs" / "batch.md").read_text(encoding="utf-8")
    for c in batch.SCHEMA:
        m = re.search(rf"^\| `{re.escape(c.name)}` \| ([^|]*)\| ([^|]*)\|", doc, re.M)
        assert m, f"docs/batch.md lacks column {c.name}"
        assert m.group(1).strip() == c.dtype and m.group(2).strip() == c.unit, c.name


def test_resume_skips_unchanged_files_and_reruns_changed_ones(fleet, client):
    root, files, per, out, table, _ = fleet
    opts = {"methods": ("rls", "smo")}
    t2, s2 = batch.run_batch(files, opts, client=client, per_file=per, out=out, resume=True)
    assert s2.skipped == len(files) and s2.ok == s2.failed == 0 and s2.samples == 0
    pd.testing.assert_frame_equal(t2.sort_values(["file", "segment", "method"])
                                  .reset_index(drop=True),
                                  table.sort_values(["file", "segment", "method"])
                                  .reset_index(drop=True))
    # a changed file (mtime) and changed options are run again
    touched = next(f for f in files if f.name == "2024-03-01_a.csv")
    st = touched.stat()
    os.utime(touched, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    t3, s3 = batch.run_batch(files, opts, client=client, per_file=per, out=out, resume=True)
    assert s3.skipped == len(files) - 1 and s3.ok == 1
    assert (_rows(t3, "2024-03-01_a.csv")["file_mtime_ns"] == st.st_mtime_ns + 1e9).all()
    assert len(t3) == len(table)
    one = [touched]
    _, s4 = batch.run_batch(one, {"methods": ("rls",)}, client=client, out=out, resume=True)
    assert s4.skipped == 0 and s4.ok == 1


def test_cli_on_an_existing_scheduler_with_channel_map_and_fingerprint(drives, client, cars,
                                                                       tmp_path, capsys):
    CAR_A = cars[0]
    root, what = drives
    out = tmp_path / "fleet.csv"
    code = run(["batch", str(root / "carA"), str(root / "carB" / "*.csv"), "--out", str(out),
                "--scheduler", client.scheduler.address, "--method", "rls",
                "--channels", str(root / "channels.csv"), "--group-by", "vehicle"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    n_ok = sum(v == "ok" for v in what.values())
    assert f"{len(what)} files: {n_ok} ok, {len(what) - n_ok} failed, 0 skipped" in cap.out
    table = batch.read_table(out)
    assert set(table["method"].dropna()) == {"rls"}
    fp = pd.read_csv(tmp_path / "fleet.fingerprint.csv")
    a = fp[fp["group"] == "A"].iloc[0]
    ok_a = table[(table["vehicle"] == "A") & (table["status"] == "ok")]
    assert a["files"] == 4 and a["segments"] == 5          # 3 drives + one of 2 segments
    assert a["f_n_Hz_n"] == (ok_a["model_used"] == "dynamic").sum() >= 3
    assert a["roll_gradient_used_deg_per_g_n"] == ok_a["model_used"].isin(
        ["dynamic", "gradient"]).sum()
    assert a["f_n_Hz_median"] == pytest.approx(CAR_A.natural_frequency_hz, rel=0.02)
    assert np.isfinite(a["roll_gradient_used_deg_per_g_drift_per_year"])  # dated drives
    assert "fingerprint" in cap.out


def test_cli_bad_input_is_one_line_and_exit_2(drives, tmp_path, capsys):
    given = drives[0] / "carA" / "2024-03-01_a.csv"
    foreign = tmp_path / "theirs.parquet"
    foreign.write_bytes(b"someone's table")
    for args, words in (
            (["batch", str(tmp_path / "none*.csv"), "--out", str(tmp_path / "r.parquet")],
             "matches no measurement file"),
            (["batch", str(tmp_path), "--out", str(tmp_path / "r.json")], "--out must end"),
            (["batch", str(tmp_path), "--out", str(tmp_path / "r.parquet"), "--workers", "0"],
             "--workers"),
            (["batch", str(given), "--out", str(given)], "outputs never replace inputs"),
            (["batch", str(given), "--out", str(foreign)], "not written by rollid"),
            # an absurd option is the command's mistake, not one error row per file
            (["batch", str(given), "--out", str(tmp_path / "r.parquet"), "--imu-height",
              "50"], "--imu-height")):
        assert run(args) == 2
        cap = capsys.readouterr()
        assert words in cap.err and len(cap.err.strip().splitlines()) == 1, cap.err
        assert "Traceback" not in cap.err


def _worker_threads():
    import os

    import numba

    return ({k: os.environ.get(k) for k in batch.WORKER_ENVIRON},
            numba.config.NUMBA_NUM_THREADS, os.getpid())


def test_local_workers_run_single_threaded(client):
    # set before each worker process starts, so numba (and OpenBLAS, OpenMP, MKL) read it
    # at import: numba's own thread count is what it read then
    info = client.run(_worker_threads)
    assert len(info) == 2 and len({pid for _, _, pid in info.values()}) == 2
    for env, numba_threads, _ in info.values():
        assert env == batch.WORKER_ENVIRON
        assert numba_threads == 1
    assert set(client.nthreads().values()) == {1}


def test_map_file_is_picklable_and_refuses_unknown_options(drives):
    root, _ = drives
    assert pickle.loads(pickle.dumps(batch.map_file)) is batch.map_file
    with pytest.raises(TypeError, match="unknown option"):
        batch.map_file(root / "carA" / "flat.csv", ay_channel="x")


def test_batch_has_every_identification_option_of_identify():
    """A new option of `rollid identify` must reach `rollid batch` too (via shared_options),
    or be one of identify's own outputs."""
    import inspect

    from rollid.cli.identify import SHARED, identify_cmd

    # (--joint makes one model of all files: a mode of identify, not a per-file option)
    own_outputs = {"files", "json_path", "series_path", "report", "force", "joint"}
    params = set(inspect.signature(identify_cmd).parameters)
    assert params - own_outputs == set(SHARED)
