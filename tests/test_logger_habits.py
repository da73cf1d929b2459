"""Real-logger habits, reproduced by the simulator and survived end to end (issue 5, item 7):
jittered time stamps and dropped samples, channel skew, road-frame a_y."""

import numpy as np
import pytest

from rollid.identify import identify_record
from rollid.io import read_record, write_table
from rollid.sim import simulate


@pytest.fixture(scope="module")
def skewed_run():
    # the simulator's skew delays the roll rate by 30 ms: a_y is 30 ms early relative to it
    return simulate("midsize_sedan", "paper", sensor="ideal", fs=100.0, skew=0.030, seed=2)


def _rel(a, b):
    return np.abs(np.array([a.k1 / b.k1, a.k2 / b.k2, a.k / b.k]) - 1)


def test_jitter_dropouts_and_skew_through_a_file(skewed_run, tmp_path):
    raw = skewed_run.raw_table(jitter=0.001, dropout=0.01, burst=2, seed=3)
    path = tmp_path / "logger.csv"
    write_table(path, raw, skewed_run.units, skewed_run.meta)
    rec = read_record(path)
    assert any("resampled" in n for n in rec.meta["notes"])
    res = identify_record(rec, methods=["rls"], skew="auto")
    est = res.identifiability["preprocessing"]["skew"]
    assert est["identifiable"] and est["delay_s"] == pytest.approx(-0.030, abs=0.002)
    r = res["rls"]
    assert r.valid and r.model_used == "dynamic"
    assert _rel(r.model, skewed_run.equivalent).max() < 0.03


def test_road_frame_channel_gives_the_body_frame_model():
    run = simulate("compact_car", "paper", sensor="ideal", fs=100.0, seed=4)
    body = identify_record(run.record, methods=["rls"])["rls"].model
    rec = run.record
    from rollid import Record

    road = Record(t=rec.t, ay=run.table["ay_road"].to_numpy(), roll_rate=rec.roll_rate,
                  roll_angle=rec.roll_angle, ay_frame="road", source="ay_road")
    got = identify_record(road, methods=["rls"])["rls"]
    assert got.valid
    assert _rel(got.model, body).max() < 0.01
