"""Parameter files: loading, unit conversion, clear errors, equivalent linear parameters."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rollid import InputError
from rollid.model import G
from rollid.sim import equivalent_linear, list_vehicles, load_vehicle, static_roll_angle
from rollid.sim.vehicle import _builtin_dir, parse_vehicle

SEDAN_TEXT = _builtin_dir().joinpath("midsize_sedan.toml").read_text(encoding="utf-8")


def test_three_builtin_cars_load():
    names = list_vehicles()
    assert {"compact_car", "midsize_sedan", "suv"} <= set(names)
    for n in names:
        v = load_vehicle(n)
        assert v.name == n and v.mass > v.sprung_mass > 0


@pytest.mark.parametrize("name", ["compact_car", "midsize_sedan", "suv"])
def test_equivalent_parameters_are_those_of_a_passenger_car(name):
    # Plausibility bands of passenger cars (eigenfrequency, damping, roll gradient).
    model, info = equivalent_linear(load_vehicle(name))
    assert 1.2 <= model.natural_frequency_hz <= 2.5
    assert 0.2 <= model.damping_ratio <= 0.5
    assert 3.0 <= model.roll_gradient_deg_per_g <= 7.0
    # The normalised parameters are the physical ones over J_xs.
    assert model.k1 * info["J_xs"] == pytest.approx(info["c_e"])
    assert model.k * info["J_xs"] == pytest.approx(info["ms_hr"])


def test_roll_gradients_order_compact_sedan_suv():
    g = {n: equivalent_linear(load_vehicle(n))[0].roll_gradient_deg_per_g for n in list_vehicles()}
    assert g["midsize_sedan"] < g["compact_car"] < g["suv"]


def test_effective_inertia_depends_on_imu_height_as_derived():
    v = load_vehicle("midsize_sedan")
    _, on_axis = equivalent_linear(v, imu_height=v.roll_axis_height)
    _, at_cog = equivalent_linear(v, imu_height=v.cog_height)
    # On the roll axis: inertia about the axis; at the CoG height: about the CoG.
    assert on_axis["J_xs"] == pytest.approx(v.roll_inertia + v.sprung_mass * v.roll_lever ** 2)
    assert at_cog["J_xs"] == pytest.approx(v.roll_inertia)


def test_c_e_from_springs_and_bars_by_hand():
    v = load_vehicle("compact_car")
    _, info = equivalent_linear(v)
    by_hand = (v.spring_rate_f * v.motion_ratio_f ** 2 * v.track_f ** 2 / 2 + v.anti_roll_bar_f
               + v.spring_rate_r * v.motion_ratio_r ** 2 * v.track_r ** 2 / 2
               + v.anti_roll_bar_r)
    assert info["c_e"] == pytest.approx(by_hand)
    # No gravity term: it sits in a_y,m (see the steady-circle test).
    assert info["c_e"] > 0 and info["c_e"] != pytest.approx(by_hand - info["ms_hr"] * G)


def test_static_roll_is_linear_for_small_and_stiffening_for_large_ay():
    v = load_vehicle("midsize_sedan")
    model, _ = equivalent_linear(v)
    assert static_roll_angle(v, 0.05) == pytest.approx(model.roll_gradient * 0.05, rel=1e-3)
    # Progressive springs / bump stops: less roll per m/s² at high a_y,m; odd symmetry.
    assert static_roll_angle(v, 8.0) < model.roll_gradient * 8.0
    assert static_roll_angle(v, -3.0) == pytest.approx(-static_roll_angle(v, 3.0), rel=1e-12)


def test_units_are_converted():
    text = SEDAN_TEXT.replace('spring_rate = { value = 26.5, unit = "N/mm"',
                              'spring_rate = { value = 26500, unit = "N/m"')
    text = text.replace('anti_roll_bar = { value = 15000, unit = "N*m/rad"',
                        f'anti_roll_bar = {{ value = {15000 * math.pi / 180!r}, unit = "N·m/deg"')
    a = parse_vehicle(SEDAN_TEXT)
    b = parse_vehicle(text)
    assert b.spring_rate_f == pytest.approx(a.spring_rate_f)
    assert b.anti_roll_bar_f == pytest.approx(a.anti_roll_bar_f)
    assert a.roll_centre_height_f == pytest.approx(0.070)  # given in mm


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "my_car.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_missing_parameter_is_named(tmp_path):
    lines = [ln for ln in SEDAN_TEXT.splitlines() if not ln.startswith("anti_roll_bar")]
    p = _write(tmp_path, "\n".join(lines))
    with pytest.raises(InputError, match=r"my_car\.toml.*missing parameter "
                                         r"'suspension\.front\.anti_roll_bar'"):
        load_vehicle(p)


def test_out_of_range_parameter_is_named(tmp_path):
    p = _write(tmp_path, SEDAN_TEXT.replace('motion_ratio = { value = 0.95,',
                                            'motion_ratio = { value = 9.5,'))
    with pytest.raises(InputError, match=r"my_car\.toml.*'suspension\.front\.motion_ratio'"
                                         r" = 9\.5 - is out of range"):
        load_vehicle(p)


def test_wrong_unit_unknown_key_and_bad_value_are_named(tmp_path):
    p = _write(tmp_path, SEDAN_TEXT.replace('wheelbase = { value = 2.80, unit = "m"',
                                            'wheelbase = { value = 2.80, unit = "ft"'))
    with pytest.raises(InputError, match=r"'geometry\.wheelbase' has unit 'ft'"):
        load_vehicle(p)
    p = _write(tmp_path, SEDAN_TEXT.replace("[geometry]\n", "[geometry]\nwheelbsae = "
                                            '{ value = 2.8, unit = "m" }\n'))
    with pytest.raises(InputError, match=r"unknown parameter.*'geometry\.wheelbsae'"):
        load_vehicle(p)
    p = _write(tmp_path, SEDAN_TEXT.replace('wheelbase = { value = 2.80,',
                                            'wheelbase = { value = "long",'))
    with pytest.raises(InputError, match=r"'geometry\.wheelbase' has a non-numeric value"):
        load_vehicle(p)
    p = _write(tmp_path, SEDAN_TEXT.replace("wheelbase = { value = 2.80, unit",
                                            "wheelbase = 2.80\nx = { unit"))
    with pytest.raises(InputError, match=r"'geometry\.wheelbase' must be written as"):
        load_vehicle(p)


def test_cross_checks_and_file_errors(tmp_path):
    text = SEDAN_TEXT.replace('cog_height = { value = 0.55,', 'cog_height = { value = 0.30,')
    p = _write(tmp_path, text.replace('roll_centre_height_front = { value = 70,',
                                      'roll_centre_height_front = { value = 700,'))
    with pytest.raises(InputError, match="must lie above the roll axis"):
        load_vehicle(p)
    with pytest.raises(InputError, match="not valid TOML"):
        load_vehicle(_write(tmp_path, "name = [unclosed"))
    with pytest.raises(InputError, match="cannot read vehicle file"):
        load_vehicle(tmp_path / "absent.toml")
    with pytest.raises(InputError, match="unknown vehicle 'sports_car'.*midsize_sedan"):
        load_vehicle("sports_car")


def test_with_rechecks_ranges():
    v = load_vehicle("suv")
    assert v.with_(anti_roll_bar_f=1000.0).anti_roll_bar_f == 1000.0
    with pytest.raises(InputError, match="anti_roll_bar"):
        v.with_(anti_roll_bar_f=-1.0)
