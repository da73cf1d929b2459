"""Shared simulated drives written as CAN logs (session-scoped: each costs ~1 s)."""

from __future__ import annotations

import pytest

from rollid.sim import simulate


@pytest.fixture(scope="session")
def run_mems():
    """The paper's drive, 40 s at 100 Hz, MEMS sensors (coarser than the DBC's LSBs)."""
    return simulate("midsize_sedan", "paper", speed_kmh=80, fs=100, sensor="mems", seed=3,
                    duration=40.0)


@pytest.fixture(scope="session")
def drive_dir(tmp_path_factory, run_mems):
    """drive.blf, drive.asc, drive.dbc and drive.csv of ``run_mems``."""
    from rollid.io.can import write_can_log

    d = tmp_path_factory.mktemp("can")
    write_can_log(run_mems, d / "drive.blf")
    write_can_log(run_mems, d / "drive.asc")
    run_mems.write(d / "drive.csv")
    return d
