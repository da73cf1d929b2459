"""Several short drives of one car together (identify_records, --joint), on known truth."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from rollid.identify import identify_record
from rollid.joint import identify_records
from rollid.model import RollModel
from rollid.record import Record

TRUE = RollModel(k1=120.0, k2=7.5, k=0.95)
FS = 100.0


def sine_drive(f: float, seed: int, model: RollModel = TRUE, duration: float = 12.0,
               amp: float = 4.0) -> Record:
    """A 12 s sine steer (a_y at one frequency, faded in and out over 1 s), simulated 10×
    finer than sampled, with MEMS-like white noise on both channels."""
    over = 10
    n = int(duration * FS) + 1
    tf = np.linspace(0.0, duration, (n - 1) * over + 1)
    fade = np.clip(tf, 0, 1) * np.clip(duration - tf, 0, 1)
    ayf = amp * np.sin(2 * np.pi * f * tf) * fade
    _, phid = model.simulate(ayf, tf[1] - tf[0])
    rng = np.random.default_rng(seed)
    return Record(t=tf[::over], ay=ayf[::over] + 0.02 * rng.standard_normal(n),
                  roll_rate=phid[::over] + math.radians(0.1) * rng.standard_normal(n),
                  source=f"sine {f} Hz")


@pytest.fixture(scope="module")
def slow_sines():
    # below half the roll eigenfrequency (1.74 Hz): each shows the gradient, not k1 and k2
    return [sine_drive(f, 11 + i) for i, f in enumerate((0.3, 0.45, 0.6))]


def test_each_alone_is_gradient_together_dynamic_within_2_percent(slow_sines):
    for r in slow_sines:
        assert identify_record(r, methods=("oe",)).identifiability["identifiable"] == "gradient"
    res = identify_records(slow_sines)
    assert res.verdict == "dynamic", res.reasons
    for name in ("k1", "k2", "k"):
        assert getattr(res.model, name) == pytest.approx(getattr(TRUE, name), rel=0.02)
    assert res.disagreeing == ()
    assert [p["identifiable_alone"] for p in res.records] == ["gradient"] * 3
    lo, hi = res.uncertainty["f_n_Hz_ci95"]
    assert lo < res.model.natural_frequency_hz < hi


def test_a_record_of_another_car_is_named(slow_sines):
    other = sine_drive(0.5, 99, model=RollModel(80.0, 6.0, 0.95))
    other = Record(t=other.t, ay=other.ay, roll_rate=other.roll_rate, source="other car")
    res = identify_records([*slow_sines[:2], other])
    assert "other car" in res.disagreeing
    assert res.verdict != "dynamic"


def test_mixed_frames_are_refused(slow_sines):
    r = slow_sines[0]
    road = Record(t=r.t, ay=r.ay, roll_rate=r.roll_rate, ay_frame="road", source="road")
    with pytest.raises(ValueError, match="mix a_y frames"):
        identify_records([r, road])


def test_cli_joint(tmp_path, slow_sines):
    from rollid.cli import run
    from rollid.io import write_table

    paths = []
    for i, r in enumerate(slow_sines):
        p = tmp_path / f"d{i}.csv"
        write_table(p, pd.DataFrame({"t": r.t, "ay": r.ay, "roll_rate": r.roll_rate}),
                    {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"}, {})
        paths.append(str(p))
    j = tmp_path / "joint.json"
    assert run(["identify", *paths, "--joint", "--json", str(j)]) == 0
    data = json.loads(j.read_text())
    assert data["identifiable"] == "dynamic"
    assert data["model"]["k1"] == pytest.approx(TRUE.k1, rel=0.02)
    lo, hi = data["model"]["k1_ci95"]
    assert lo < data["model"]["k1"] < hi
    assert len(data["records"]) == 3
    assert run(["identify", paths[0], "--joint"]) == 2      # one record: a usage error
