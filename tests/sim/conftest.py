"""Shared simulated drives (session-scoped: each costs ~0.5 s)."""

from __future__ import annotations

import pytest

from rollid.sim import list_vehicles, simulate


@pytest.fixture(scope="session")
def paper_runs() -> dict:
    """The paper's 100 s identification drive of each built-in car, ideal sensors."""
    return {v: simulate(v, "paper", sensor="ideal") for v in list_vehicles()}
