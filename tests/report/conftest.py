"""Session fixtures: hand-built identifications and a chromium binary (if present)."""

from __future__ import annotations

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
    """Path to a chromium binary, or a skip saying there is none.

    Installing it is the job of ``.ci/run`` (Debian's ``chromium`` when missing and root),
    never of a test fixture.
    """
    path = find_chromium()
    if path is None:
        pytest.skip("no chromium on PATH: the report is not rendered in a browser here "
                    "(.ci/run installs Debian's 'chromium' when run as root)")
    return path
