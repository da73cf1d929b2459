"""Shared fixtures of the CLI tests: a recorded drive as a file, and a runner."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rollid.io import write_table
from rollid.model import RollModel
from rollid.testing import linear_drive

TRUE = RollModel(200.0, 12.0, 1.4)


@pytest.fixture(scope="session")
def drive():
    return linear_drive(TRUE, fs=100.0, duration=60.0, oversample=4)


@pytest.fixture(scope="session")
def drive_file(tmp_path_factory, drive):
    """The drive as a CSV in non-SI units (g, deg/s, deg), the way a logger writes it."""
    path = tmp_path_factory.mktemp("drive") / "drive.csv"
    table = pd.DataFrame({"t": drive.t, "ay": drive.ay / 9.80665,
                          "roll_rate": np.degrees(drive.roll_rate),
                          "roll_angle": np.degrees(drive.roll_angle)})
    write_table(path, table, {"t": "s", "ay": "g", "roll_rate": "deg/s", "roll_angle": "deg"},
                {"what": "linear plant k1=200, k2=12, k=1.4"})
    return path
