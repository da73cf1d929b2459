"""The rollid process: malloc tuning (glibc) that never overrides the user's own."""

import subprocess
import sys

import pytest

import rollid.cli as cli


def test_malloc_tuning_is_applied_on_glibc_and_skipped_when_the_user_sets_malloc(monkeypatch):
    calls = []

    class Libc:
        def mallopt(self, param, value):
            calls.append((param, value))
            return 1

    import ctypes

    monkeypatch.setattr(ctypes, "CDLL", lambda name: Libc())
    monkeypatch.setattr(sys, "platform", "linux")
    for k in [k for k in list(__import__("os").environ) if k.startswith("MALLOC_")]:
        monkeypatch.delenv(k)
    monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    cli._tune_malloc()
    assert calls == list(cli._MALLOC)
    calls.clear()
    monkeypatch.setenv("MALLOC_ARENA_MAX", "2")
    cli._tune_malloc()
    monkeypatch.delenv("MALLOC_ARENA_MAX")
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=1000000")
    cli._tune_malloc()
    assert calls == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux only")
def test_malloc_tuning_runs_for_real():
    # in a child process: the setting is process-wide and must not leak into the tests
    res = subprocess.run([sys.executable, "-c", "import rollid.cli as c; c._tune_malloc()"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
