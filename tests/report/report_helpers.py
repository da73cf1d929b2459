"""Identification objects built by hand from a known linear plant, and a headless browser.

The report must work before (and independently of) the real identifiers, so these
helpers simulate the plant with a known RollModel and fake plausible histories:
parameters that converge from a wrong start to slightly-off final values, and an
online roll angle whose error decays.  The truths the tests check against are the
plant model and these constructions, never the report's own output.
"""

from __future__ import annotations

import pathlib
import shutil
import subprocess

import numpy as np

from rollid import Identification, MethodResult, Record, RollModel
from rollid.result import settle_time

TRUTH = RollModel(200.0, 12.0, 1.4)


def paper_like_ay(fs: float = 100.0, duration: float = 100.0, seed: int = 0) -> tuple[
        np.ndarray, np.ndarray, np.ndarray]:
    """(t, a_y,m, steer): ramp, steps, then a 0.1-4 Hz sine sweep, as in the paper's drive."""
    t = np.arange(0.0, duration, 1.0 / fs)
    ay = np.zeros_like(t)
    ramp = (t >= 2) & (t < 12)
    ay[ramp] = 0.4 * (t[ramp] - 2)
    ay[(t >= 12) & (t < 15)] = 4.0
    steps = (t >= 15) & (t < 35)
    ay[steps] = 3.0 * np.sign(np.sin(2 * np.pi * (t[steps] - 15) / 8.0) + 1e-9)
    sweep = t >= 35
    ts = t[sweep] - 35
    span = duration - 35
    f0, f1 = 0.1, 4.0
    phase = 2 * np.pi * (f0 * ts + 0.5 * (f1 - f0) / span * ts**2)
    ay[sweep] = 3.0 * np.sin(phase)
    # A little broadband content keeps coherence up between sweep passes.
    rng = np.random.default_rng(seed)
    ay = ay + 0.05 * rng.standard_normal(t.size)
    steer = np.radians(15.0) * ay / 4.0
    return t, ay, steer


def fake_method(method: str, rec: Record, final: RollModel, tau: float, start: float,
                known_k: bool = False, valid: bool = True, reasons: tuple[str, ...] = ()
                ) -> MethodResult:
    """A MethodResult whose histories converge (time constant ``tau``) to ``final``."""
    t = rec.t
    decay = np.exp(-(t - t[0]) / tau)
    hist = {}
    for i, name in enumerate(("k1", "k2", "k")):
        fin = getattr(final, name)
        h = fin * (1.0 + 0.8 * decay * np.cos(2 * np.pi * (t - t[0]) / (3 + i)))
        if name == "k" and known_k:
            h = np.full_like(t, fin)
        h[t < t[0] + start] = np.nan  # undefined before the estimator has data
        hist[name] = h
    phi_f, phid_f = final.simulate(rec.ay, rec.dt)
    phi_on = phi_f + np.radians(0.5) * decay * np.sin(2 * np.pi * t)
    phid_on = phid_f + np.radians(3.0) * decay * np.cos(2 * np.pi * t)
    settle = {n: settle_time(t, h) for n, h in hist.items()}
    return MethodResult(method=method, config="default", model=final if valid else None,
                        valid=valid, reasons=reasons, t=t, k1=hist["k1"], k2=hist["k2"],
                        k=hist["k"], settle=settle, roll_angle=phi_on, roll_rate=phid_on,
                        roll_angle_final=phi_f, roll_rate_final=phid_f,
                        diagnostics={"condition_number": 123.4, "excited_fraction": 0.8})


def make_identification(*, reference: bool = True, fs: float = 100.0, duration: float = 100.0,
                        rls_valid: bool = True, notes: tuple[str, ...] = ("simulated drive",),
                        ) -> Identification:
    t, ay, steer = paper_like_ay(fs, duration)
    phi, phid = TRUTH.simulate(ay, 1.0 / fs)
    rec = Record(t=t, ay=ay, roll_rate=phid, roll_angle=phi if reference else None,
                 steer=steer, speed=np.full_like(t, 80 / 3.6), source="test-drive.csv",
                 channels={"t": "Time", "ay": "Car.ay", "roll_rate": "Car.RollVel",
                           "roll_angle": "Car.Roll", "steer": "Driver.Steer",
                           "speed": "Car.v"},
                 units={"t": "s", "ay": "m/s^2", "roll_rate": "deg/s", "roll_angle": "deg",
                        "steer": "deg", "speed": "km/h"},
                 meta={"notes": list(notes), "vehicle": "test sedan"})
    rls = fake_method("rls", rec, TRUTH.with_(k1=201.0, k2=12.3, k=1.41), tau=6.0, start=0.5,
                      valid=rls_valid,
                      reasons=() if rls_valid else ("unstable discrete poles",))
    smo = fake_method("smo", rec, TRUTH.with_(k1=199.4, k2=11.9), tau=3.0, start=0.0,
                      known_k=True)
    return Identification(record=rec, methods={"rls": rls, "smo": smo})


def find_chromium() -> str | None:
    for cand in ("/usr/bin/chromium", "chromium", "chromium-browser"):
        path = shutil.which(cand)
        if path:
            return path
    return None


def run_chromium(chromium: str, tmp: pathlib.Path, url: str, *args: str,
                 timeout: float = 90) -> subprocess.CompletedProcess:
    """Headless chromium with everything that could reach the network switched off."""
    cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", "--disable-dev-shm-usage", f"--user-data-dir={tmp / 'profile'}",
           *args, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)


class _TableParser:
    """Cells of every ``<table id=...>`` as text, via the standard library's HTML parser."""

    def __init__(self) -> None:
        from html.parser import HTMLParser

        outer = self

        class P(HTMLParser):
            def handle_starttag(self, tag, attrs):
                outer.start(tag, dict(attrs))

            def handle_endtag(self, tag):
                outer.end(tag)

            def handle_data(self, data):
                outer.data(data)

        self.parser = P()
        self.tables: dict[str, list[list[str]]] = {}
        self.stack: list[str | None] = []
        self.row: list[str] | None = None
        self.cell: list[str] | None = None

    def start(self, tag, attrs):
        if tag == "table":
            self.stack.append(attrs.get("id"))
            if attrs.get("id"):
                self.tables[attrs["id"]] = []
        elif tag == "tr" and self.stack and self.stack[-1]:
            self.row = []
        elif tag in ("td", "th") and self.row is not None:
            self.cell = []

    def end(self, tag):
        if tag == "table" and self.stack:
            self.stack.pop()
        elif tag in ("td", "th") and self.cell is not None and self.row is not None:
            self.row.append(" ".join("".join(self.cell).split()))
            self.cell = None
        elif tag == "tr" and self.row is not None and self.stack and self.stack[-1]:
            self.tables[self.stack[-1]].append(self.row)
            self.row = None

    def data(self, data):
        if self.cell is not None:
            self.cell.append(data)


def html_tables(text: str) -> dict[str, list[list[str]]]:
    """``{table id: rows of cell texts}`` of an HTML page."""
    p = _TableParser()
    p.parser.feed(text)
    return p.tables


def first_number(cell: str) -> float:
    """The leading number of a table cell such as ``'201 (+0.5 %)'``."""
    import re

    m = re.match(r"\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)", cell)
    assert m, f"no number in {cell!r}"
    return float(m.group(1))
