import math

import pytest

from rollid.io.units import parse_unit, split_name_unit, unit_for_role, unit_from_suffix
from rollid.record import InputError


@pytest.mark.parametrize(("text", "dimension", "si_per_unit"), [
    ("rad", "angle", 1.0),
    ("deg", "angle", math.pi / 180),
    ("°", "angle", math.pi / 180),
    ("mrad", "angle", 1e-3),
    ("deg*3.14/180", "angle", math.pi / 3.14),
    ("deg314", "angle", math.pi / 3.14),
    ("rad/s", "angular rate", 1.0),
    ("deg/s", "angular rate", math.pi / 180),
    ("°/s", "angular rate", math.pi / 180),
    ("deg/s*3.14/180", "angular rate", math.pi / 3.14),
    ("m/s^2", "acceleration", 1.0),
    ("m/s²", "acceleration", 1.0),
    ("m/s2", "acceleration", 1.0),
    ("[m/s^2]", "acceleration", 1.0),
    ("g", "acceleration", 9.80665),
    ("km/h", "speed", 1000 / 3600),
    ("m/s", "speed", 1.0),
    ("mph", "speed", 1609.344 / 3600),
    ("s", "time", 1.0),
    ("ms", "time", 1e-3),
])
def test_known_units_convert_to_si(text, dimension, si_per_unit):
    u = parse_unit(text)
    assert u is not None
    assert u.dimension == dimension
    assert u.factor == pytest.approx(si_per_unit, rel=1e-12)


def test_deg314_recovers_true_radians():
    # A value stored as deg*3.14/180 (the ROADVIEW files) must come back as true radians.
    deg = 2.2
    stored = deg * 3.14 / 180
    assert stored * parse_unit("deg314").factor == pytest.approx(math.radians(deg), rel=1e-14)


def test_unknown_unit_names_channel():
    with pytest.raises(InputError, match="unknown unit 'furlong/s'") as exc:
        unit_for_role("furlong/s", "roll_rate", source="f.csv", channel="RR")
    assert "channel 'RR'" in str(exc.value) and "f.csv" in str(exc.value)


def test_wrong_dimension_is_refused():
    with pytest.raises(InputError, match="is an angle, but ay needs an acceleration"):
        unit_for_role("deg", "ay", channel="ay")


def test_name_unit_split_and_suffix():
    assert split_name_unit("ay [m/s^2]") == ("ay", "m/s^2")
    assert split_name_unit("roll_rate (deg/s)") == ("roll_rate", "deg/s")
    assert split_name_unit("Car.ay") == ("Car.ay", None)
    assert unit_from_suffix("acc_y_right_mps2") == "m/s^2"
    assert unit_from_suffix("gyro_x_fwd_radps") == "rad/s"
    assert unit_from_suffix("Roll") is None
