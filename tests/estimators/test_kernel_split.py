"""The kernels split where the paper's equations split give bit-identical results.

The digests were recorded on the unsplit kernels (observer ``_run`` in one 308-line loop,
``rls_identifier`` in one); the splits (the observer's twice: its steps and injection, then
its drive, gate, delayed solve, unpack/pack and outputs) moved code into inlined helpers
without changing one operation, so every output array must be the same to the last bit.
The observer uses only +, −, ×, ÷ and √ (exactly rounded everywhere); the RLS kernel's
z→s conversion also calls log and atan2, so its digests assume this platform's libm.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from rollid import RollModel
from rollid.estimators._kernels import observer as OK
from rollid.estimators.differentiators import make_differentiator
from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.testing import truth_drive

LIGHT = RollModel(200.0, 12.0, 1.4)
DRIVE = truth_drive(LIGHT, 100.0, 30.0, noise_ay=0.05, noise_rate=math.radians(0.1),
                    seed=3)

OBSERVERS = {
    # recorded with the default of then, align="central" (align="smooth", a new rule
    # and not a split, has no digest here)
    "central": {"align": "central"},
    "paper": "paper",
    "explicit": {"discretization": "explicit", "align": "central"},
    "quartic": {"align": "quartic"},
    "none": {"align": "none", "filter_regressors": False},
    "delayed": {"solver": "delayed", "align": "central"},
    "forgetting": {"forgetting": 0.999, "lowpass_order": 6, "align": "central"},
    "dudt": {"drive": "dudt", "discretization": "explicit", "align": "central"},
}
RLS = {
    "default": {},
    "paper": "paper",
    "constant": {"forgetting": "constant", "lam": 0.999, "gate": False},
    "variable": {"forgetting": "variable", "lam": 0.99},
    "joseph": {"covariance_update": "joseph"},
    "two taps, no decimation": {"input_taps": 2, "identify_fs": None},
}


def digest(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def observer_digest(name: str) -> str:
    kw = OBSERVERS[name]
    if kw == "paper":
        obs = SlidingModeObserver.paper(0.01, LIGHT.k, 260.0, 15.6)
    else:
        obs = SlidingModeObserver(0.01, LIGHT.k, 260.0, 15.6, **kw)
    out, st = obs.process(DRIVE.ay, DRIVE.roll_rate, obs.initial_state())
    # The digests predate the state's layout tag (slot S_TAG) and the slot S_V3 (v at
    # i − 3, for align="smooth"), both inserted before the filters: without them the
    # state has the layout they were recorded with.
    assert st[OK.S_TAG] == OK.STATE_TAG
    return digest([*(out[k] for k in sorted(out)), np.delete(st, [OK.S_TAG, OK.S_V3])])


def rls_digest(name: str) -> str:
    kw = RLS[name]
    if kw == "paper":
        est = RecursiveLeastSquares.paper(0.01, make_differentiator("levant-explicit", 0.01))
    else:
        est = RecursiveLeastSquares(0.01, **kw)
    out, st = est.run(DRIVE.ay, DRIVE.roll_rate)
    return digest([out.k1, out.k2, out.k, out.status, out.updated, out.roll_angle,
                   out.roll_rate, out.forgetting, st])


OBSERVER_DIGESTS: dict[str, str] = {
    'central': '1e08cf339d3f9001',
    'paper': 'fedfb85feed55a25',
    'explicit': 'b1400d7b96d77074',
    'quartic': '83f20eb744e2a643',
    'none': '1ae04913e55f011e',
    'delayed': '7a7446822b48267c',
    'forgetting': 'b75645ce17ab91f5',
    'dudt': '7cb656f072b580cf',
}
RLS_DIGESTS: dict[str, str] = {
    'default': 'd0d06373edfca22a',
    'paper': '7209703cba9cbbd9',
    'constant': '17372297949f87fc',
    'variable': '3a45328ca19c1e71',
    'joseph': 'a038613902483ac2',
    'two taps, no decimation': '45240a3276391716',
}


@pytest.mark.parametrize("name", list(OBSERVERS))
def test_observer_bit_identical(name):
    assert observer_digest(name) == OBSERVER_DIGESTS[name]


@pytest.mark.parametrize("name", list(RLS))
def test_rls_bit_identical(name):
    assert rls_digest(name) == RLS_DIGESTS[name]
