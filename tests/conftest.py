"""Where the measured drives are, and what happens when they are not there.

Tests that need the team's measured drives take the ``shared_data`` fixture. The drives
are read in place (never copied into the repo) from ``$ROLLID_SHARED_DATA`` if set, else
from ``../shared/data`` beside the repository. Where they are absent those tests skip with
one reason; with ``ROLLID_REQUIRE_SHARED=1`` (set by ``.ci/run`` when the drives exist) such
a skip is a failure, so CI can never pass by skipping them.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("ROLLID_SHARED_DATA") or REPO.parent / "shared" / "data")
REQUIRE_SHARED = os.environ.get("ROLLID_REQUIRE_SHARED", "") not in ("", "0")
#: the one skip reason of every test that needs the measured drives
SKIP_REASON = (f"measured drives not found at {SHARED_DATA} "
               "(set ROLLID_SHARED_DATA to the folder holding real/)")


def require_shared_data() -> Path:
    """The shared data folder; skip (or, under ROLLID_REQUIRE_SHARED=1, fail) without it."""
    if (SHARED_DATA / "real").is_dir():
        return SHARED_DATA
    if REQUIRE_SHARED:
        pytest.fail(f"{SKIP_REASON}, and ROLLID_REQUIRE_SHARED=1 forbids skipping it")
    pytest.skip(SKIP_REASON)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The team's measured drives, read in place (never copied into the repo)."""
    return require_shared_data()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    # A skip raised some other way (skipif, a helper) still must not pass CI silently.
    outcome = yield
    rep = outcome.get_result()
    if REQUIRE_SHARED and rep.skipped and "measured drives not found" in str(rep.longrepr):
        rep.outcome = "failed"
        rep.longrepr = f"skipped under ROLLID_REQUIRE_SHARED=1: {SKIP_REASON}"


@pytest.fixture
def cli(capsys):
    """Run ``rollid ARGS`` in-process; return (exit status, stdout, stderr)."""
    from rollid.cli import run

    def call(*args):
        code = run([str(a) for a in args])
        captured = capsys.readouterr()
        return code, captured.out, captured.err
    return call
