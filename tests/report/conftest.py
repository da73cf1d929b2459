"""Session fixtures: hand-built identifications and a chromium binary."""

from __future__ import annotations

import os
import subprocess

import pytest
from report_helpers import find_chromium, make_identification

from rollid import Identification


@pytest.fixture(scope="session")
def ident_ref() -> Identification:
    return make_identification(reference=True)


@pytest.fixture(scope="session")
def ident_noref() -> Identification:
    return make_identification(reference=False)


@pytest.fixture(scope="session")
def chromium() -> str:
    """Path to a chromium binary; installed from Debian when missing and running as root.

    Absent and not installable is a failure, not a skip: the report's promise is that it
    renders in a real browser, and a skipped check would hide a broken promise.
    """
    path = find_chromium()
    if path is None and hasattr(os, "geteuid") and os.geteuid() == 0:
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "update"], check=True, env=env, capture_output=True,
                       timeout=600)
        subprocess.run(["apt-get", "install", "-y", "chromium"], check=True, env=env,
                       capture_output=True, timeout=1200)
        path = find_chromium()
    if path is None:
        pytest.fail("chromium is not installed and could not be installed (need root and "
                    "Debian's 'chromium' package)")
    return path


