"""Shared fixtures of the io tests: a known drive and the real data folder."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from rollid.model import RollModel
from rollid.testing import linear_drive


@pytest.fixture(scope="session")
def drive():
    """20 s of a linear plant at 100 Hz, with a reference roll angle."""
    return linear_drive(RollModel(200.0, 12.0, 1.4), fs=100.0, duration=20.0, oversample=4)


@pytest.fixture
def digest():
    """sha256 of a file, to prove the readers never modify their input."""
    return lambda path: hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
