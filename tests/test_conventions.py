"""Named mistakes: a flipped channel, a_y in g and a forward-right-down frame are said."""

from __future__ import annotations

import re

import pytest

from rollid.conventions import check_conventions, convention_notes
from rollid.model import G, RollModel
from rollid.record import Record
from rollid.testing import linear_drive

PLANT = RollModel(200.0, 12.0, 1.4)


@pytest.fixture(scope="module")
def drive():
    return linear_drive(PLANT, fs=100.0, duration=60.0, oversample=4)


def _rec(d, ay=None, rr=None, names=None, units=None):
    return Record(t=d.t, ay=d.ay if ay is None else ay,
                  roll_rate=d.roll_rate if rr is None else rr,
                  channels=names or {"ay": "ay", "roll_rate": "roll_rate"},
                  units=units or {"ay": "m/s^2"}, source="drive.csv")


def test_a_right_record_gets_no_note(drive) -> None:
    rec = _rec(drive)
    assert convention_notes(rec) == []
    chk = check_conventions(rec)
    # the plant's own gradient, independently: k/k1 in deg/g
    assert chk.gradient_deg_per_g == pytest.approx(PLANT.roll_gradient_deg_per_g, rel=0.02)
    assert chk.rho > 0.9


@pytest.mark.parametrize("flip", ["ay", "roll_rate"])
def test_a_flipped_channel_names_the_sign_convention(drive, flip) -> None:
    rec = _rec(drive, ay=-drive.ay if flip == "ay" else None,
               rr=-drive.roll_rate if flip == "roll_rate" else None)
    (note,) = convention_notes(rec)
    assert note.startswith("sign convention:") and "anti-correlated" in note
    assert "--imu-frame FRD" in note and "--flip ay" in note
    assert check_conventions(rec).gradient_deg_per_g == pytest.approx(
        -PLANT.roll_gradient_deg_per_g, rel=0.02)


def test_a_phone_frame_is_named_from_the_channel(drive) -> None:
    rec = _rec(drive, ay=-drive.ay, names={"ay": "acc_y_right_mps2",
                                           "roll_rate": "gyro_x_fwd_radps"})
    (note,) = convention_notes(rec)
    assert "'acc_y_right_mps2' says an axis points right or down" in note
    assert "forward-right-down (FRD)" in note and "--imu-frame FRD" in note


def test_ay_in_g_suggests_the_unit(drive) -> None:
    rec = _rec(drive, ay=drive.ay / G)
    notes = convention_notes(rec)
    assert len(notes) == 1 and "--unit ay=g" in notes[0]
    m = re.search(r"\(([\d.]+) deg/g if it is in g\)", notes[0])
    assert m and float(m.group(1)) == pytest.approx(PLANT.roll_gradient_deg_per_g, rel=0.02)
    # said in g: nothing to suggest
    assert convention_notes(_rec(drive, ay=drive.ay / G, units={"ay": "g"})) == []


def test_no_excitation_says_nothing(drive) -> None:
    quiet = _rec(drive, ay=-drive.ay * 1e-3, rr=drive.roll_rate * 1e-3)
    assert convention_notes(quiet) == []


def test_identify_carries_the_note(drive) -> None:
    from rollid.identify import identify_record

    ident = identify_record(_rec(drive, ay=-drive.ay), methods=("rls",))
    assert any(n.startswith("sign convention:") for n in ident.notes)
