"""The simulate() contract the other parts of rollid build on."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rollid import InputError, Record, RollModel
from rollid.sim import simulate


def test_run_contents(paper_runs):
    run = paper_runs["midsize_sedan"]
    rec = run.record
    assert isinstance(rec, Record) and isinstance(run.equivalent, RollModel)
    assert rec.source == "simulation:midsize_sedan/paper"
    assert rec.ay_frame == "body"
    assert rec.n == 10001 and rec.duration == pytest.approx(100.0)
    for role in ("roll_angle", "speed", "steer"):
        assert getattr(rec, role) is not None
    cols = set(run.table.columns)
    assert {"t", "ay", "roll_rate", "roll_angle", "yaw_rate", "speed", "steer", "ay_road",
            "ay_true", "roll_rate_true", "roll_angle_true"} <= cols
    assert set(run.units) == cols
    assert run.units["ay"] == "m/s^2" and run.units["roll_rate"] == "rad/s"
    meta = json.loads(json.dumps(run.meta))  # JSON-serialisable
    for key in ("vehicle", "manoeuvre", "sensor", "seed", "equivalent", "J_xs", "ms_hr"):
        assert key in meta
    assert meta["equivalent"]["k1"] == pytest.approx(run.equivalent.k1)
    # J_xs and m_s·h_r turn the normalised model back into c_e and m_s·h_r.
    phys = run.equivalent.physical(meta["J_xs"])
    assert phys.c_e == pytest.approx(meta["c_e"]) and phys.ms_hr == pytest.approx(meta["ms_hr"])
    assert rec.meta["vehicle"] == "midsize_sedan"


def test_record_channels_are_the_measured_ones():
    run = simulate("compact_car", "sine", sensor="mems", duration=5.0)
    assert np.array_equal(run.record.ay, run.table["ay"])
    assert np.array_equal(run.record.roll_rate, run.table["roll_rate"])
    assert not np.array_equal(run.record.ay, run.table["ay_true"])


def test_imu_position_changes_the_equivalent_inertia():
    low = simulate("suv", "step", sensor="ideal", duration=3.0, imu_position=(0.0, 0.0, 0.2))
    high = simulate("suv", "step", sensor="ideal", duration=3.0, imu_position=(0.0, 0.0, 0.9))
    assert low.meta["J_xs"] > high.meta["J_xs"]
    assert low.equivalent.roll_gradient == pytest.approx(high.equivalent.roll_gradient)


@pytest.mark.parametrize("kw, match", [
    ({"speed_kmh": 0.0}, "speed_kmh"), ({"fs": -1.0}, "fs"), ({"seed": -2}, "seed"),
    ({"bank_angle": 1.0}, "bank_angle"), ({"duration": 0.0}, "duration"),
    ({"ay_target": 14.0}, "beyond what vehicle 'midsize_sedan' reaches"),
    ({"vehicle": "tractor"}, "unknown vehicle"),
])
def test_bad_arguments(kw, match):
    args = {"manoeuvre": "step", "duration": 2.0, **kw}
    with pytest.raises(InputError, match=match):
        simulate(**args)
