"""Vehicle parameter sets: loading, checking, and the equivalent linear roll parameters.

A parameter set is a TOML file (``src/rollid/sim/vehicles/*.toml`` for the built-in
cars) in which every number carries its unit and its source::

    [suspension.front]
    spring_rate = { value = 26.5, unit = "N/mm", source = "ride frequency 1.25 Hz" }

Units are converted to SI on loading; a missing, unknown, mistyped, wrongly-unitted
or out-of-range parameter raises :class:`rollid.InputError` naming the file and the
parameter.  See ``docs/simulator.md`` for the model the parameters feed.

Equivalent linear roll parameters
---------------------------------
Linearising the simulator's roll equation about straight driving (small φ, linear
spring/damper slopes at ride height) gives exactly the paper's model (Tafner et al.
2012, eq. 6) in terms of the accelerometer reading a_y,m::

    J_xs·φ̈ + d_e·φ̇ + c_e·φ = m_s·h_r·a_y,m

with
    c_e = Σ_axles (k_w·t²/2 + c_arb),     k_w = k_spring·MR²   (wheel rate)
    d_e = Σ_axles (c_bump + c_rebound)·MR²·t²/4
    h_r = h_s − h_ra,  h_ra = h_rc,f + (h_rc,r − h_rc,f)·a_s/L   (roll axis below the CoG)
    J_xs = J_x,CoG + m_s·h_r·(h_r − z_s)

where z_s is the accelerometer's height above the roll axis.  Why this J_xs: about the
roll axis the sprung mass obeys J_A·φ̈ = m_s·h_r·(a_y·cosφ + g·sin φ) − M_susp with
J_A = J_x,CoG + m_s·h_r²; a sensor z_s above the axis reads
a_y,m = a_y·cosφ + g·sinφ − z_s·φ̈, so substituting a_y,m moves m_s·h_r·z_s·φ̈ to the
left.  A sensor on the roll axis (z_s = 0) gives J_A; one at the CoG height
(z_s = h_r) gives J_x,CoG.  The gravity term m_s·g·h_r·φ is *not* subtracted from
c_e: it is already inside a_y,m (input side), as the steady-circle test verifies
(φ/a_y,m = m_s·h_r/c_e).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize

from ..model import G, RollModel
from ..record import InputError
from . import _kernels as K

__all__ = ["VehicleParams", "equivalent_linear", "list_vehicles", "load_vehicle",
           "static_roll_angle"]

# Units accepted for each SI unit, with the factor that converts to SI.
_DEG = math.pi / 180.0
_UNITS: dict[str, dict[str, float]] = {
    "kg": {"kg": 1.0, "t": 1000.0},
    "m": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "m^2": {"m^2": 1.0},
    "N": {"N": 1.0, "kN": 1e3},
    "N/m": {"N/m": 1.0, "N/mm": 1e3, "kN/m": 1e3},
    "N*s/m": {"N*s/m": 1.0, "kN*s/m": 1e3},
    "m/s": {"m/s": 1.0, "mm/s": 1e-3},
    "N*m/rad": {"N*m/rad": 1.0, "N*m/deg": 1.0 / _DEG, "kN*m/rad": 1e3},
    "N/rad": {"N/rad": 1.0, "N/deg": 1.0 / _DEG, "kN/rad": 1e3},
    "kg*m^2": {"kg*m^2": 1.0},
    "rad/rad": {"rad/rad": 1.0, "deg/deg": 1.0, "-": 1.0},
    "-": {"-": 1.0, "1": 1.0, "%": 0.01},
}


def _norm_unit(u: str) -> str:
    u = u.strip().replace("·", "*").replace("²", "^2").replace(" ", "*").replace("⋅", "*")
    if u.startswith("Nm") or u.startswith("kNm"):
        u = u.replace("Nm", "N*m", 1)
    return u.replace("Ns/", "N*s/")


def _p(path: str, unit: str, lo: float, hi: float, doc: str, *, lo_open: bool = False) -> Any:
    return field(metadata={"path": path, "unit": unit, "range": (lo, hi), "doc": doc,
                           "lo_open": lo_open})


@dataclass(frozen=True)
class VehicleParams:
    """One vehicle's parameters in SI units (see the TOML files for meaning and sources).

    Axle quantities come in pairs ``*_f`` (front) and ``*_r`` (rear).  Spring and damper
    rates are at the spring/damper; ``motion_ratio`` (spring travel per wheel travel)
    refers them to the wheel.  Bump-stop gap and rate are at the wheel.
    """

    name: str
    description: str
    sprung_mass: float = _p("mass.sprung_mass", "kg", 50, 2e4, "sprung mass m_s", lo_open=True)
    unsprung_mass_f: float = _p("mass.unsprung_mass_front", "kg", 0, 2000, "front axle")
    unsprung_mass_r: float = _p("mass.unsprung_mass_rear", "kg", 0, 2000, "rear axle")
    cog_to_front_axle: float = _p("mass.cog_to_front_axle", "m", 0.05, 10, "sprung CoG a_s")
    cog_height: float = _p("mass.cog_height", "m", 0.1, 3.0, "sprung CoG above ground h_s")
    roll_inertia: float = _p("mass.roll_inertia", "kg*m^2", 1, 1e5, "J_x of the sprung mass "
                             "about its CoG")
    yaw_inertia: float = _p("mass.yaw_inertia", "kg*m^2", 10, 1e6, "I_z of the whole car")
    unsprung_cog_height_f: float = _p("mass.unsprung_cog_height_front", "m", 0.05, 1.5, "")
    unsprung_cog_height_r: float = _p("mass.unsprung_cog_height_rear", "m", 0.05, 1.5, "")
    wheelbase: float = _p("geometry.wheelbase", "m", 0.5, 10, "L")
    track_f: float = _p("geometry.track_front", "m", 0.5, 3.0, "t_f")
    track_r: float = _p("geometry.track_rear", "m", 0.5, 3.0, "t_r")
    roll_centre_height_f: float = _p("geometry.roll_centre_height_front", "m", -0.3, 1.5, "")
    roll_centre_height_r: float = _p("geometry.roll_centre_height_rear", "m", -0.3, 1.5, "")
    steering_ratio: float = _p("steering.ratio", "-", 3, 50, "steering-wheel / road-wheel")
    roll_steer_f: float = _p("steering.roll_steer_front", "rad/rad", -0.5, 0.5, "")
    roll_steer_r: float = _p("steering.roll_steer_rear", "rad/rad", -0.5, 0.5, "")
    spring_rate_f: float = _p("suspension.front.spring_rate", "N/m", 1e3, 1e6, "")
    spring_rate_r: float = _p("suspension.rear.spring_rate", "N/m", 1e3, 1e6, "")
    motion_ratio_f: float = _p("suspension.front.motion_ratio", "-", 0.2, 2.0, "")
    motion_ratio_r: float = _p("suspension.rear.motion_ratio", "-", 0.2, 2.0, "")
    progression_f: float = _p("suspension.front.progression", "-", 0, 5, "rate rise at 50 mm")
    progression_r: float = _p("suspension.rear.progression", "-", 0, 5, "rate rise at 50 mm")
    bump_stop_gap_f: float = _p("suspension.front.bump_stop_gap", "m", 0.001, 0.5, "")
    bump_stop_gap_r: float = _p("suspension.rear.bump_stop_gap", "m", 0.001, 0.5, "")
    bump_stop_rate_f: float = _p("suspension.front.bump_stop_rate", "N/m", 0, 1e7, "")
    bump_stop_rate_r: float = _p("suspension.rear.bump_stop_rate", "N/m", 0, 1e7, "")
    damper_bump_f: float = _p("suspension.front.damper_bump", "N*s/m", 0, 1e5, "")
    damper_bump_r: float = _p("suspension.rear.damper_bump", "N*s/m", 0, 1e5, "")
    damper_rebound_f: float = _p("suspension.front.damper_rebound", "N*s/m", 0, 1e5, "")
    damper_rebound_r: float = _p("suspension.rear.damper_rebound", "N*s/m", 0, 1e5, "")
    damper_knee_f: float = _p("suspension.front.damper_knee", "m/s", 0.005, 5, "")
    damper_knee_r: float = _p("suspension.rear.damper_knee", "m/s", 0.005, 5, "")
    damper_digression_f: float = _p("suspension.front.damper_digression", "-", 0.02, 3, "")
    damper_digression_r: float = _p("suspension.rear.damper_digression", "-", 0.02, 3, "")
    anti_roll_bar_f: float = _p("suspension.front.anti_roll_bar", "N*m/rad", 0, 1e6, "")
    anti_roll_bar_r: float = _p("suspension.rear.anti_roll_bar", "N*m/rad", 0, 1e6, "")
    tyre_nominal_load_f: float = _p("tyre.front.nominal_load", "N", 100, 1e5, "F_z0")
    tyre_nominal_load_r: float = _p("tyre.rear.nominal_load", "N", 100, 1e5, "F_z0")
    cornering_stiffness_f: float = _p("tyre.front.cornering_stiffness", "N/rad", 1e3, 1e6, "")
    cornering_stiffness_r: float = _p("tyre.rear.cornering_stiffness", "N/rad", 1e3, 1e6, "")
    cornering_peak_load_f: float = _p("tyre.front.cornering_stiffness_peak_load", "-", 0.8, 10,
                                      "p_Ky2")
    cornering_peak_load_r: float = _p("tyre.rear.cornering_stiffness_peak_load", "-", 0.8, 10,
                                      "p_Ky2")
    friction_f: float = _p("tyre.front.friction", "-", 0.1, 2.0, "mu at F_z0")
    friction_r: float = _p("tyre.rear.friction", "-", 0.1, 2.0, "mu at F_z0")
    friction_load_sens_f: float = _p("tyre.front.friction_load_sensitivity", "-", -0.9, 0.5,
                                     "p_Dy2")
    friction_load_sens_r: float = _p("tyre.rear.friction_load_sensitivity", "-", -0.9, 0.5,
                                     "p_Dy2")
    shape_factor_f: float = _p("tyre.front.shape_factor", "-", 1.0, 2.0, "C")
    shape_factor_r: float = _p("tyre.rear.shape_factor", "-", 1.0, 2.0, "C")
    curvature_factor_f: float = _p("tyre.front.curvature_factor", "-", -10, 0.99, "E")
    curvature_factor_r: float = _p("tyre.rear.curvature_factor", "-", -10, 0.99, "E")
    relaxation_length_f: float = _p("tyre.front.relaxation_length", "m", 0.02, 3, "")
    relaxation_length_r: float = _p("tyre.rear.relaxation_length", "m", 0.02, 3, "")
    drag_area: float = _p("resistance.drag_area", "m^2", 0, 20, "c_d·A")
    rolling_resistance: float = _p("resistance.rolling_resistance", "-", 0, 0.2, "f_r")
    imu_x: float = _p("logger.imu_x", "m", -5, 5, "IMU ahead of the sprung CoG")
    imu_y: float = _p("logger.imu_y", "m", -2, 2, "IMU left of the centre line")
    imu_height: float = _p("logger.imu_height", "m", 0, 3, "IMU above ground")
    source: str = "built-in"

    # -- derived geometry ---------------------------------------------------
    @property
    def mass(self) -> float:
        """Total mass m [kg]."""
        return self.sprung_mass + self.unsprung_mass_f + self.unsprung_mass_r

    @property
    def cog_to_front_axle_total(self) -> float:
        """Distance a [m] of the whole car's CoG behind the front axle."""
        return (self.sprung_mass * self.cog_to_front_axle
                + self.unsprung_mass_r * self.wheelbase) / self.mass

    @property
    def roll_axis_height(self) -> float:
        """Roll axis height below the sprung CoG, h_ra [m] (interpolated between axles)."""
        f = self.cog_to_front_axle / self.wheelbase
        return self.roll_centre_height_f + (self.roll_centre_height_r
                                            - self.roll_centre_height_f) * f

    @property
    def roll_lever(self) -> float:
        """h_r: sprung CoG above the roll axis [m]."""
        return self.cog_height - self.roll_axis_height

    @property
    def wheel_rates(self) -> tuple[float, float]:
        """Spring rates referred to the wheel, k·MR² [N/m] (front, rear)."""
        return (self.spring_rate_f * self.motion_ratio_f ** 2,
                self.spring_rate_r * self.motion_ratio_r ** 2)

    def with_(self, **changes: Any) -> VehicleParams:
        """A copy with some parameters changed (SI units), re-checked."""
        from dataclasses import replace
        new = replace(self, **changes)
        _check_ranges(new, new.source)
        return new

    def as_dict(self) -> dict[str, Any]:
        """Parameters in SI as a flat JSON-serialisable dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


_PARAM_FIELDS = [f for f in fields(VehicleParams) if "path" in f.metadata]


def _check_ranges(v: VehicleParams, source: str) -> None:
    for f in _PARAM_FIELDS:
        val = getattr(v, f.name)
        lo, hi = f.metadata["range"]
        unit = f.metadata["unit"]
        if not (isinstance(val, (int, float)) and math.isfinite(val)):
            raise InputError(f"parameter '{f.metadata['path']}' must be a finite number, "
                             f"got {val!r}", source=source)
        if val < lo or val > hi or (f.metadata["lo_open"] and val <= lo):
            raise InputError(f"parameter '{f.metadata['path']}' = {val:g} {unit} is out of "
                             f"range [{lo:g}, {hi:g}] {unit}", source=source)
    # Cross-checks the per-parameter ranges cannot express.
    if not v.cog_to_front_axle < v.wheelbase:
        raise InputError(f"parameter 'mass.cog_to_front_axle' = {v.cog_to_front_axle:g} m must "
                         f"be less than the wheelbase {v.wheelbase:g} m", source=source)
    if v.roll_lever <= 0.0:
        raise InputError(f"parameter 'mass.cog_height' = {v.cog_height:g} m must lie above the "
                         f"roll axis ({v.roll_axis_height:g} m at the CoG)", source=source)


def _builtin_dir() -> Any:
    return resources.files("rollid.sim").joinpath("vehicles")


def list_vehicles() -> list[str]:
    """Names of the built-in parameter sets (files in ``rollid/sim/vehicles``)."""
    return sorted(p.name[:-5] for p in _builtin_dir().iterdir() if p.name.endswith(".toml"))


def load_vehicle(vehicle: str | Path | VehicleParams) -> VehicleParams:
    """Load a parameter set by built-in name (see :func:`list_vehicles`) or TOML path.

    Raises :class:`rollid.InputError` naming the file and the parameter for anything
    missing, unknown, non-numeric, in an unknown unit or out of range.
    """
    if isinstance(vehicle, VehicleParams):
        return vehicle
    name = str(vehicle)
    if isinstance(vehicle, str) and name in list_vehicles():
        text = _builtin_dir().joinpath(name + ".toml").read_text(encoding="utf-8")
        return parse_vehicle(text, source=f"built-in vehicle '{name}'", default_name=name)
    path = Path(vehicle)
    if not path.suffix and not path.exists():
        raise InputError(f"unknown vehicle {name!r}; built-in vehicles are "
                         f"{', '.join(list_vehicles())}, or give the path of a .toml file")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read vehicle file ({exc.strerror})", source=str(path)) from None
    return parse_vehicle(text, source=str(path), default_name=path.stem)


def parse_vehicle(text: str, *, source: str = "vehicle", default_name: str = "vehicle"
                  ) -> VehicleParams:
    """Parse the TOML text of a parameter set (see :func:`load_vehicle`)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", source=source) from None
    values: dict[str, Any] = {}
    seen: set[str] = set()
    for f in _PARAM_FIELDS:
        path = f.metadata["path"]
        node: Any = doc
        for part in path.split("."):
            if not isinstance(node, dict) or part not in node:
                raise InputError(f"missing parameter '{path}' (unit {f.metadata['unit']})",
                                 source=source)
            node = node[part]
        seen.add(path)
        values[f.name] = _to_si(node, path, f.metadata["unit"], source)
    unknown = [p for p in _leaf_paths(doc) if p not in seen and p not in ("name", "description")]
    if unknown:
        raise InputError(f"unknown parameter(s) {', '.join(repr(u) for u in unknown)} "
                         "(a typo? see docs/simulator.md for the list)", source=source)
    v = VehicleParams(name=str(doc.get("name", default_name)),
                      description=str(doc.get("description", "")), source=source, **values)
    _check_ranges(v, source)
    return v


def _leaf_paths(doc: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for key, val in doc.items():
        path = f"{prefix}{key}"
        if isinstance(val, dict) and "value" not in val:
            out.extend(_leaf_paths(val, path + "."))
        else:
            out.append(path)
    return out


def _to_si(node: Any, path: str, si_unit: str, source: str) -> float:
    if not isinstance(node, dict) or "value" not in node or "unit" not in node:
        raise InputError(f"parameter '{path}' must be written as "
                         f"{{ value = <number>, unit = \"{si_unit}\", source = \"...\" }}",
                         source=source)
    val = node["value"]
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise InputError(f"parameter '{path}' has a non-numeric value {val!r}", source=source)
    unit = _norm_unit(str(node["unit"]))
    factors = _UNITS[si_unit]
    if unit not in factors:
        raise InputError(f"parameter '{path}' has unit {node['unit']!r}, expected one of "
                         f"{', '.join(factors)}", source=source)
    return float(val) * factors[unit]


# -- derived model quantities -------------------------------------------------------

def sensor_height_above_roll_axis(v: VehicleParams, imu_height: float | None = None) -> float:
    """z_s [m]: accelerometer height above the roll axis."""
    return (v.imu_height if imu_height is None else imu_height) - v.roll_axis_height


def equivalent_linear(v: VehicleParams, imu_height: float | None = None
                      ) -> tuple[RollModel, dict[str, float]]:
    """Equivalent linear roll model of a parameter set (formulas in the module docstring).

    Returns the :class:`RollModel` (k1 = c_e/J_xs, k2 = d_e/J_xs, k = m_s·h_r/J_xs) and a
    dict with J_xs, ms_hr, c_e, d_e, h_r, h_ra, J_x_cog, J_roll_axis, z_s in SI.
    """
    kwf, kwr = v.wheel_rates
    c_e = (kwf * v.track_f ** 2 / 2 + v.anti_roll_bar_f
           + kwr * v.track_r ** 2 / 2 + v.anti_roll_bar_r)
    d_e = ((v.damper_bump_f + v.damper_rebound_f) * v.motion_ratio_f ** 2 * v.track_f ** 2 / 4
           + (v.damper_bump_r + v.damper_rebound_r) * v.motion_ratio_r ** 2 * v.track_r ** 2 / 4)
    h_r = v.roll_lever
    ms_hr = v.sprung_mass * h_r
    z_s = sensor_height_above_roll_axis(v, imu_height)
    j_xs = v.roll_inertia + ms_hr * (h_r - z_s)
    if j_xs <= 0:
        raise InputError(f"the IMU height {z_s + v.roll_axis_height:g} m makes the effective "
                         "roll inertia non-positive", source=v.source)
    info = {"J_xs": j_xs, "ms_hr": ms_hr, "c_e": c_e, "d_e": d_e, "h_r": h_r,
            "h_ra": v.roll_axis_height, "J_x_cog": v.roll_inertia,
            "J_roll_axis": v.roll_inertia + ms_hr * h_r, "z_s": z_s,
            "m_s": v.sprung_mass}
    return RollModel.from_physical(J_xs=j_xs, c_e=c_e, d_e=d_e, ms_hr=ms_hr), info


def static_roll_angle(v: VehicleParams, ay_m: float) -> float:
    """Steady roll angle [rad] of the *nonlinear* suspension at a steady reading a_y,m [m/s²].

    Solves M_susp(φ, 0) = m_s·h_r·a_y,m (springs with progression and bump stops, anti-roll
    bars, sin φ wheel-travel geometry): the exact steady state of the simulator's roll
    equation, used to check the simulator independently of its integrator.
    """
    p = kernel_parameters(v)
    ms_hr = v.sprung_mass * v.roll_lever

    def resid(phi: float) -> float:
        return (K.axle_roll_moment(phi, 0.0, p, K.P_SUSP_F, v.track_f)
                + K.axle_roll_moment(phi, 0.0, p, K.P_SUSP_R, v.track_r) - ms_hr * ay_m)

    lim = 0.5
    return float(scipy.optimize.brentq(resid, -lim, lim, xtol=1e-14))


def understeer_gradient(v: VehicleParams) -> float:
    """Linear understeer gradient [rad per m/s²] at road-wheel level from the tyres'
    cornering stiffness at static load (roll steer neglected); used for initial guesses."""
    p = kernel_parameters(v)
    m, a, wb = v.mass, v.cog_to_front_axle_total, v.wheelbase
    b = wb - a

    def ky(base: int, fz: float) -> float:
        return p[base + 1] * math.sin(2 * math.atan(fz / (p[base + 2] * p[base])))

    cf = 2 * ky(K.P_TYRE_F, m * G * b / wb / 2)
    cr = 2 * ky(K.P_TYRE_R, m * G * a / wb / 2)
    return m * b / (wb * cf) - m * a / (wb * cr)


def kernel_parameters(v: VehicleParams, *, bank: float = 0.0, imu: tuple[float, float, float]
                      | None = None, kp: float = 2.0, ki: float = 1.0) -> np.ndarray:
    """The flat parameter vector of the compiled model (indices in ``_kernels``)."""
    p = np.zeros(K.N_PARAMS)
    m = v.mass
    a = v.cog_to_front_axle_total
    h_cg = (v.sprung_mass * v.cog_height + v.unsprung_mass_f * v.unsprung_cog_height_f
            + v.unsprung_mass_r * v.unsprung_cog_height_r) / m
    h_r = v.roll_lever
    p[K.P_M], p[K.P_MS], p[K.P_MUF], p[K.P_MUR] = (m, v.sprung_mass, v.unsprung_mass_f,
                                                   v.unsprung_mass_r)
    p[K.P_A], p[K.P_B], p[K.P_L] = a, v.wheelbase - a, v.wheelbase
    p[K.P_HRA], p[K.P_HR], p[K.P_HCG] = v.roll_axis_height, h_r, h_cg
    p[K.P_HUF], p[K.P_HUR] = v.unsprung_cog_height_f, v.unsprung_cog_height_r
    p[K.P_IA] = v.roll_inertia + v.sprung_mass * h_r ** 2
    p[K.P_IZ] = v.yaw_inertia
    p[K.P_TF], p[K.P_TR] = v.track_f, v.track_r
    p[K.P_HRCF], p[K.P_HRCR] = v.roll_centre_height_f, v.roll_centre_height_r
    p[K.P_RATIO], p[K.P_RSF], p[K.P_RSR] = v.steering_ratio, v.roll_steer_f, v.roll_steer_r
    for base, sfx in ((K.P_SUSP_F, "f"), (K.P_SUSP_R, "r")):
        mr = getattr(v, "motion_ratio_" + sfx)
        p[base] = getattr(v, "spring_rate_" + sfx) * mr ** 2
        # progression = relative rise of the wheel rate at 50 mm: dF/dz = k·(1 + 3·c3·z²).
        p[base + 1] = getattr(v, "progression_" + sfx) / (3 * 0.05 ** 2)
        p[base + 2] = getattr(v, "bump_stop_gap_" + sfx)
        p[base + 3] = getattr(v, "bump_stop_rate_" + sfx)
        p[base + 4] = getattr(v, "damper_bump_" + sfx) * mr ** 2
        p[base + 5] = getattr(v, "damper_rebound_" + sfx) * mr ** 2
        p[base + 6] = getattr(v, "damper_knee_" + sfx) / mr  # damper knee -> wheel velocity
        p[base + 7] = getattr(v, "damper_digression_" + sfx)
        p[base + 8] = getattr(v, "anti_roll_bar_" + sfx)
    for base, sfx in ((K.P_TYRE_F, "f"), (K.P_TYRE_R, "r")):
        fz0 = getattr(v, "tyre_nominal_load_" + sfx)
        pky2 = getattr(v, "cornering_peak_load_" + sfx)
        p[base] = fz0
        # Scale so that K_y(F_z0) equals the stated cornering stiffness.
        p[base + 1] = getattr(v, "cornering_stiffness_" + sfx) / math.sin(2 * math.atan(1 / pky2))
        p[base + 2] = pky2
        p[base + 3] = getattr(v, "friction_" + sfx)
        p[base + 4] = getattr(v, "friction_load_sens_" + sfx)
        p[base + 5] = getattr(v, "shape_factor_" + sfx)
        p[base + 6] = getattr(v, "curvature_factor_" + sfx)
        p[base + 7] = getattr(v, "relaxation_length_" + sfx)
    p[K.P_CDA], p[K.P_FRR] = v.drag_area, v.rolling_resistance
    p[K.P_BANK] = bank
    p[K.P_KP], p[K.P_KI] = kp, ki
    x_s, y_s, z_h = (v.imu_x, v.imu_y, v.imu_height) if imu is None else imu
    # The kernel's reference point is the whole car's CoG, x_s is given from the sprung CoG.
    p[K.P_XS] = x_s + a - v.cog_to_front_axle
    p[K.P_YS], p[K.P_ZS] = y_s, z_h - v.roll_axis_height
    p[K.P_ES] = a - v.cog_to_front_axle
    return p
