"""A folder of short simulated drives in several formats, and one dask cluster for them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rollid.io import write_table
from rollid.model import RollModel
from rollid.testing import linear_drive

#: The plants of the drives (independent of what rollid estimates: simulated 4x finer
#: than sampled by rollid.testing.linear_drive).
CAR_A = RollModel(200.0, 12.0, 1.4)
CAR_B = RollModel(120.0, 8.0, 0.9)
UNITS = {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad"}


def _table(model: RollModel, duration: float, seed: int) -> pd.DataFrame:
    d = linear_drive(model, fs=100.0, duration=duration, oversample=4)
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"t": d.t, "ay": d.ay + 0.02 * rng.standard_normal(d.t.size),
                         "roll_rate": d.roll_rate + 1e-4 * rng.standard_normal(d.t.size),
                         "roll_angle": d.roll_angle})


@pytest.fixture(scope="session")
def cars() -> tuple[RollModel, RollModel]:
    return CAR_A, CAR_B


@pytest.fixture(scope="session")
def drives(tmp_path_factory):
    """(folder, {name: what}) — car A in CSV, Parquet and MDF4 on three dates, car B in
    CSV under other channel names (needs the channel map), a CSV with a gap (two
    segments), a broken file and a drive without lateral excitation."""
    root = tmp_path_factory.mktemp("fleet")
    (root / "carA").mkdir()
    (root / "carB").mkdir()
    what = {}
    for i, (name, dur) in enumerate([("carA/2024-03-01_a.csv", 40.0),
                                     ("carA/2024-03-08_b.parquet", 40.0),
                                     ("carA/2024-03-15_c.mf4", 40.0)]):
        write_table(root / name, _table(CAR_A, dur, i), UNITS)
        what[name] = "ok"
    b = _table(CAR_B, 40.0, 7).rename(columns={"ay": "lat_acc", "roll_rate": "gyro_x"})
    write_table(root / "carB/drive1.csv", b, {"t": "s", "lat_acc": "m/s^2", "gyro_x": "rad/s",
                                              "roll_angle": "rad"})
    what["carB/drive1.csv"] = "ok"
    gap = _table(CAR_A, 60.0, 3)
    gap = gap[(gap.t < 29.0) | (gap.t > 31.0)]
    write_table(root / "carA/2024-03-20_gap.csv", gap, UNITS)
    what["carA/2024-03-20_gap.csv"] = "ok"
    (root / "carA/broken.csv").write_text("t,ay,roll_rate\n0,1,x\n0.01,\x00\x00,3\n")
    what["carA/broken.csv"] = "error"
    flat = _table(CAR_A, 20.0, 5)
    flat["ay"] = 1e-4 * np.random.default_rng(9).standard_normal(len(flat))
    flat["roll_rate"] = 1e-3 * np.random.default_rng(10).standard_normal(len(flat))
    write_table(root / "carA/flat.csv", flat, UNITS)
    what["carA/flat.csv"] = "error"
    (root / "channels.csv").write_text("file,ay,roll_rate,vehicle\ncarB/*.csv,lat_acc,gyro_x,B\n"
                                       "carA/*,,,A\n")
    return root, what


@pytest.fixture(scope="package")
def client():
    """One LocalCluster of two worker processes for all cluster tests of this folder."""
    from rollid.batch import open_client

    with open_client(workers=2) as c:
        yield c
