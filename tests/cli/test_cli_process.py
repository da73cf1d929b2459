"""The rollid process: malloc tuning (glibc) and single-threaded numeric libraries, never
overriding the user's own settings."""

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


def test_the_rollid_process_runs_single_threaded_blas_unless_the_user_says_otherwise():
    # in a child process: the variables must be set before numpy is imported, as `main` does
    code = ("import os, sys, rollid.cli as c; assert 'numpy' not in sys.modules; "
            "c.single_threaded_defaults(); import numpy; "
            "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'])")
    env = {k: v for k, v in __import__("os").environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                        "NUMBA_NUM_THREADS")}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["1", "1"]
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**env, "OPENBLAS_NUM_THREADS": "4"}, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["4", "1"]


def test_single_threaded_defaults_keep_what_the_environment_sets():
    from rollid.threads import SINGLE_THREADED, single_threaded_defaults

    environ = {"OMP_NUM_THREADS": "8"}
    done = single_threaded_defaults(environ)
    assert environ["OMP_NUM_THREADS"] == "8" and "OMP_NUM_THREADS" not in done
    assert all(environ[k] == v for k, v in SINGLE_THREADED.items() if k != "OMP_NUM_THREADS")
