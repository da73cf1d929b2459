"""The friendly simulator API: :func:`simulate` a test drive, get a :class:`SimulationRun`.

Pipeline: vehicle parameters (:mod:`.vehicle`) → steering programme (:mod:`.manoeuvres`)
scaled to the target lateral acceleration → fixed-step RK4 of the nonlinear vehicle at
the internal rate (:mod:`._kernels`, compiled) → sensor models sampling at the logger
rate (:mod:`.sensors`) → :class:`rollid.Record` + full table + metadata.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.optimize
import scipy.signal

from .. import __version__
from ..model import G, RollModel
from ..record import InputError, Record
from . import _kernels as K
from .manoeuvres import Manoeuvre, get_manoeuvre
from .sensors import SensorModel, apply_channel, get_sensor
from .vehicle import (
    VehicleParams,
    equivalent_linear,
    kernel_parameters,
    load_vehicle,
    understeer_gradient,
)

__all__ = ["SimulationRun", "ground_truth_fit", "simulate", "steering_amplitude"]

#: Default internal integration step [s] (RK4).
DT_INTERNAL = 1e-3

# Measured channels, then their noise-free readings, then further ground truth.
UNITS: dict[str, str] = {
    "t": "s", "ay": "m/s^2", "ay_road": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad",
    "yaw_rate": "rad/s", "speed": "m/s", "steer": "rad",
    "ay_true": "m/s^2", "ay_road_true": "m/s^2", "roll_rate_true": "rad/s",
    "roll_angle_true": "rad", "yaw_rate_true": "rad/s", "speed_true": "m/s", "steer_true": "rad",
    "roll_acc_true": "rad/s^2", "ay_cog_true": "m/s^2", "sideslip_true": "rad",
    "road_wheel_angle_true": "rad", "fz_fl_true": "N", "fz_fr_true": "N", "fz_rl_true": "N",
    "fz_rr_true": "N", "bank_angle_true": "rad", "roll_angle_abs_true": "rad",
}
_MEASURED = ("ay", "ay_road", "roll_rate", "roll_angle", "yaw_rate", "speed", "steer")


@dataclass(frozen=True, eq=False)
class SimulationRun:
    """One simulated test drive.

    record : the :class:`rollid.Record` (measured a_y,m in the body frame, roll rate,
        reference roll angle relative to the road, speed, steering-wheel angle).
    table : every logged channel at the logger rate (measured, ``*_true`` noise-free
        readings, and further ground truth); SI units in :attr:`units`.
    equivalent : the vehicle's equivalent linear roll model (see
        :func:`rollid.sim.vehicle.equivalent_linear`).
    meta : JSON-serialisable description (vehicle, manoeuvre, sensor, seed, equivalent
        parameters, ``J_xs``, ``ms_hr``).
    """

    record: Record
    table: pd.DataFrame
    units: dict[str, str]
    equivalent: RollModel
    meta: dict[str, Any]
    _truth: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def internal(self) -> dict[str, np.ndarray]:
        """Ground truth on the internal integration grid (key ``t`` and the ``*_true``
        signals plus ``roll_acc_true``), for checks that need more than the logger rate."""
        return self._truth

    def raw_table(self, *, jitter: float = 0.0, dropout: float = 0.0, burst: int = 1,
                  seed: int | None = None) -> pd.DataFrame:
        """The table as an imperfect logger writes it: time stamps with jitter and lost samples.

        jitter : RMS of Gaussian time-stamp noise [s], clipped to ±0.45 sample so that the
            order is kept; dropout : fraction of samples lost; burst : samples lost per
            event.  The values are those of the real sampling instants (column
            ``t_true``); only the stamps ``t`` are wrong.  The :attr:`record` stays uniform.
        """
        fs = self.meta["fs"]
        if not (math.isfinite(jitter) and jitter >= 0):
            raise InputError(f"jitter must be >= 0 s, got {jitter!r}")
        if not (0 <= dropout < 1):
            raise InputError(f"dropout must be a fraction in [0, 1), got {dropout!r}")
        if not (isinstance(burst, int) and burst >= 1):
            raise InputError(f"burst must be a positive integer, got {burst!r}")
        rng = np.random.default_rng([self.meta["seed"] if seed is None else seed, 7919])
        tab = self.table.copy()
        n = len(tab)
        tab.insert(1, "t_true", tab["t"].to_numpy())
        if jitter > 0:
            lim = 0.45 / fs
            tab["t"] = tab["t"].to_numpy() + np.clip(rng.normal(0.0, jitter, n), -lim, lim)
        if dropout > 0:
            keep = np.ones(n, dtype=bool)
            n_events = rng.binomial(n, dropout / burst)
            for s in rng.integers(0, n, n_events):
                keep[s:s + burst] = False
            tab = tab[keep].reset_index(drop=True)
        return tab

    def write(self, path: str | Path, **raw: Any) -> list[Path]:
        """Write the table and its metadata with :func:`rollid.io.write_table` (format by
        suffix); keyword arguments go to :meth:`raw_table`."""
        from ..io import write_table

        tab = self.raw_table(**raw) if raw else self.table
        units = {c: self.units.get(c, "s") for c in tab.columns}
        return write_table(path, tab, units, self.meta)


def ground_truth_fit(truth: dict[str, np.ndarray], t_from: float = 0.0
                     ) -> dict[str, float] | None:
    """Least-squares fit of φ̈ = −k1·φ − k2·φ̇ + k·a_y,m on the noise-free internal truth.

    The best any linear roll model can do on this run: with a nonlinear suspension it
    differs from the small-signal equivalent parameters (e.g. digressive dampers lower the
    effective k2 at large roll rates).  ``None`` when the run has no roll excitation.
    Returns k1, k2, k and ``residual_rel`` (RMS residual / RMS of k·a_y,m).
    """
    sel = truth["t"] >= t_from
    phi, phid = truth["roll_angle_true"][sel], truth["roll_rate_true"][sel]
    aym, phidd = truth["ay_true"][sel], truth["roll_acc_true"][sel]
    if np.ptp(phi) < 1e-6 or np.ptp(aym) < 1e-4:
        return None
    a = np.column_stack([-phi, -phid, aym])
    theta, *_ = np.linalg.lstsq(a, phidd, rcond=None)
    res = phidd - a @ theta
    scale = float(np.sqrt(np.mean((theta[2] * aym) ** 2)))
    return {"k1": float(theta[0]), "k2": float(theta[1]), "k": float(theta[2]),
            "residual_rel": float(np.sqrt(np.mean(res ** 2)) / scale) if scale else math.nan}


def _check_number(name: str, val: Any, lo: float, hi: float, unit: str) -> float:
    try:
        x = float(val)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {val!r}") from None
    if not (math.isfinite(x) and lo <= x <= hi):
        raise InputError(f"{name} = {val!r} {unit} is out of range [{lo:g}, {hi:g}] {unit}")
    return x


def _run_kernel(p: np.ndarray, x0: np.ndarray, sw_half: np.ndarray, v: float, h: float,
                bank_half: np.ndarray | None = None, bankdd_half: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    vref = np.full(sw_half.size, v)
    if bank_half is None:
        bank_half = np.full(sw_half.size, p[K.P_BANK])
        bankdd_half = np.zeros(sw_half.size)
    return K.integrate(x0, np.ascontiguousarray(sw_half), vref,
                       np.ascontiguousarray(bank_half, dtype=float),
                       np.ascontiguousarray(bankdd_half, dtype=float), p, h)


#: A road's bank cannot change within a wheelbase: the profile is smoothed over this length
#: [m] before it is differentiated (the bank rate reaches the roll gyro, β̈ the roll balance).
BANK_SMOOTHING_M = 5.0


def check_bank_profile(profile: Any, source: str = "bank profile"
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(distance [m], bank [rad]) of a bank profile: a pair of arrays or an (n, 2) array,
    at least two points, finite, distances increasing, banks within ±0.35 rad. Raises
    :class:`InputError` naming ``source`` (the file it came from)."""
    arr = np.asarray(profile, dtype=float)
    if arr.ndim == 2 and arr.shape[1] == 2 and arr.shape[0] != 2:
        arr = arr.T
    if arr.ndim != 2 or arr.shape[0] != 2 or arr.shape[1] < 2:
        raise InputError("bank profile: give (distance [m], bank [rad]) arrays of the same "
                         "length, at least two points", source=source)
    dist, beta = arr
    if not (np.all(np.isfinite(dist)) and np.all(np.isfinite(beta))):
        raise InputError("bank profile: distances and banks must be finite", source=source)
    if np.any(np.diff(dist) <= 0):
        raise InputError("bank profile: distances must increase", source=source)
    if np.any(np.abs(beta) > 0.35):
        raise InputError("bank profile: a bank beyond ±0.35 rad (20 deg) is not a road",
                         source=source)
    return dist, beta


def bank_on_grid(profile: Any, speed: float, t: np.ndarray, bank0: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Road bank β(t), β̇ and β̈ on the time grid ``t`` [s] of a drive at ``speed`` [m/s].

    profile : (distance [m], bank [rad]) pair of arrays, or an (n, 2) array, linearly
        interpolated (held beyond its ends) and smoothed over :data:`BANK_SMOOTHING_M`;
        ``None`` gives the constant ``bank0``.
    """
    if profile is None:
        z = np.zeros(t.size)
        return np.full(t.size, bank0), z, z
    dist, beta = check_bank_profile(profile)
    b = np.interp(speed * t, dist, beta) + bank0
    dt = float(t[1] - t[0])
    fc = speed / (2.0 * BANK_SMOOTHING_M)          # Hz: a wavelength of twice the smoothing
    if b.size > 64 and fc < 0.4 / dt:
        sos = scipy.signal.butter(2, fc, fs=1.0 / dt, output="sos")
        b = scipy.signal.sosfiltfilt(sos, b)
    bd = np.gradient(b, dt)
    return b, bd, np.gradient(bd, dt)


_AMP_CACHE: dict[tuple[bytes, float, float], float] = {}


def steering_amplitude(vehicle: VehicleParams, speed: float, ay_target: float) -> float:
    """Steering-wheel angle [rad] giving |ay_target| [m/s²] in steady cornering at ``speed``
    [m/s] on a flat road.

    Found on the nonlinear model itself, as on a test track: a quasi-static ramp steer
    locates the crossing, a constant-steer run corrects it (secant step with the ramp's
    slope); about 0.1 % accurate.  Raises :class:`InputError` if the car cannot reach it.
    """
    target = abs(ay_target)
    if target == 0:
        return 0.0
    p = kernel_parameters(vehicle)
    key = (p.tobytes(), round(speed, 9), round(target, 9))
    if key in _AMP_CACHE:
        return _AMP_CACHE[key]
    h = DT_INTERNAL
    x0 = np.zeros(K.N_STATES)
    x0[K.S_VX] = speed
    _, info = equivalent_linear(vehicle)
    grad = info["ms_hr"] / info["c_e"]
    k_tot = (understeer_gradient(vehicle)
             + (vehicle.roll_steer_r - vehicle.roll_steer_f) * grad)
    a_lin = vehicle.steering_ratio * target * (vehicle.wheelbase / speed ** 2 + max(k_tot, 0))
    ay_max = 0.0
    for factor in (2.0, 6.0):
        t_ramp = 15.0
        th = np.arange(int(round((t_ramp + 0.5) / h)) * 2 + 1) * h / 2
        sw_half = factor * a_lin * np.clip((th - 0.5) / t_ramp, 0, 1)
        _, aux = _run_kernel(p, x0, sw_half, speed, h)
        ay = aux[:, K.A_AY]
        sw = sw_half[::2]
        ay_max = float(np.max(ay))
        above = np.flatnonzero(ay >= target)
        if above.size:
            i = int(above[0])
            a1 = float(np.interp(target, ay[i - 1:i + 1], sw[i - 1:i + 1]))
            j0 = max(i - 200, 1)
            slope = float((ay[i] - ay[j0]) / max(sw[i] - sw[j0], 1e-12))
            break
    else:
        raise InputError(f"ay_target = {ay_target:g} m/s² is beyond what vehicle "
                         f"'{vehicle.name}' reaches at {speed * 3.6:g} km/h (about "
                         f"{ay_max:.1f} m/s² in a ramp steer)")
    th = np.arange(int(round(5.0 / h)) * 2 + 1) * h / 2
    _, aux = _run_kernel(p, x0, a1 * np.clip(th, 0, 1), speed, h)
    ay_end = float(np.mean(aux[-500:, K.A_AY]))
    a2 = a1 + (target - ay_end) / slope if slope > 0 else a1
    amp = float(min(max(a2, 0.5 * a1), 2.0 * a1))
    _AMP_CACHE[key] = amp
    return amp


def _bank_equilibrium_roll(p: np.ndarray, v: VehicleParams, bank: float) -> float:
    # Body roll relative to the road at rest on a banked road: M_susp(φ) = m_s·g·h_r·sin(φ+β).
    ms_hr = v.sprung_mass * v.roll_lever

    def resid(phi: float) -> float:
        return (K.axle_roll_moment(phi, 0.0, p, K.P_SUSP_F, v.track_f)
                + K.axle_roll_moment(phi, 0.0, p, K.P_SUSP_R, v.track_r)
                - ms_hr * G * math.sin(phi + bank))

    return float(scipy.optimize.brentq(resid, -0.5, 0.5, xtol=1e-14)) if bank else 0.0


@dataclass(frozen=True)
class _Settings:
    """The checked arguments of :func:`simulate`, SI units."""

    veh: VehicleParams
    man: Manoeuvre
    sens: SensorModel
    speed_kmh: float
    speed: float          # m/s
    fs: float
    bank: float
    ay_target: float
    seed: int
    imu: tuple[float, float, float]
    decim: int            # RK4 steps per logger sample
    h: float              # the internal step [s]
    n_out: int            # logger samples
    n_int: int            # internal steps


def _settings(vehicle: Any, manoeuvre: Any, speed_kmh: Any, fs: Any, sensor: Any, seed: Any,
              ay_target: Any, duration: Any, bank_angle: Any, dt: Any, imu_position: Any,
              skew: Any) -> _Settings:
    """Every argument checked (an :class:`InputError` naming it) and the internal grid: an
    integer number of RK4 steps per logger sample."""
    veh = load_vehicle(vehicle)
    man = get_manoeuvre(manoeuvre)
    sens = get_sensor(sensor)
    if skew is not None:
        sens = sens.with_(skew=_check_number("skew", skew, -1.0, 1.0, "s"))
    speed_kmh = _check_number("speed_kmh", speed_kmh, 5.0, 300.0, "km/h")
    fs = _check_number("fs", fs, 1.0, 20000.0, "Hz")
    dt = _check_number("dt", dt, 1e-5, 5e-3, "s")
    bank = _check_number("bank_angle", bank_angle, -0.35, 0.35, "rad")
    ay_target = _check_number("ay_target", ay_target, -15.0, 15.0, "m/s²")
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    dur = man.duration if duration is None else _check_number("duration", duration, 0.5,
                                                             7200.0, "s")
    if imu_position is not None:
        if len(imu_position) != 3:
            raise InputError("imu_position must be (x, y, height) in m")
        imu = tuple(_check_number(f"imu_position[{i}]", c, -5.0, 5.0, "m")
                    for i, c in enumerate(imu_position))
    else:
        imu = (veh.imu_x, veh.imu_y, veh.imu_height)
    decim = max(1, int(math.ceil((1.0 / fs) / dt - 1e-9)))
    n_out = int(math.floor(dur * fs + 1e-9)) + 1
    return _Settings(veh=veh, man=man, sens=sens, speed_kmh=speed_kmh, speed=speed_kmh / 3.6,
                     fs=fs, bank=bank, ay_target=ay_target, seed=seed, imu=imu, decim=decim,
                     h=1.0 / (fs * decim), n_out=n_out, n_int=(n_out - 1) * decim)


def _steering(s: _Settings, amplitude: Any, manoeuvre_options: dict[str, Any] | None
              ) -> tuple[float, np.ndarray, np.ndarray]:
    """The driver: (amplitude [rad], half-step times, steering-wheel angle at the half
    steps RK4 evaluates), the manoeuvre scaled to ``ay_target`` unless given."""
    if not s.man.scaled:
        amp = 1.0
    elif amplitude is not None:
        amp = _check_number("amplitude", amplitude, -20.0, 20.0, "rad")
    else:
        amp = math.copysign(steering_amplitude(s.veh, s.speed, s.ay_target), s.ay_target)
    rng_man = np.random.default_rng([int(s.seed), 104729])
    t_half = np.arange(2 * s.n_int + 1) * (s.h / 2)
    sw_half = s.man.steering(t_half, amp, rng_man, **(manoeuvre_options or {}))
    if sw_half.shape != t_half.shape or not np.all(np.isfinite(sw_half)):
        raise InputError(f"manoeuvre '{s.man.name}' produced an invalid steering signal")
    return amp, t_half, sw_half


def _vehicle(s: _Settings, sw_half: np.ndarray, t_half: np.ndarray, bank_profile: Any
             ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The nonlinear vehicle on the road: (states, auxiliary outputs) on the internal grid
    and the road's bank (β, β̇, β̈ at the half steps), from rest at the bank's equilibrium
    roll."""
    p = kernel_parameters(s.veh, bank=s.bank, imu=s.imu)
    bank_half, bankd_half, bankdd_half = bank_on_grid(bank_profile, s.speed, t_half, s.bank)
    x0 = np.zeros(K.N_STATES)
    x0[K.S_VX] = s.speed
    x0[K.S_PHI] = _bank_equilibrium_roll(p, s.veh, float(bank_half[0]))
    xs, aux = _run_kernel(p, x0, sw_half, s.speed, s.h, bank_half, bankdd_half)
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(aux))):
        raise InputError("the simulation diverged; lower dt or the amplitude")
    return xs, aux, (bank_half, bankd_half, bankdd_half)


def _sensed(xs: np.ndarray, aux: np.ndarray, sw_half: np.ndarray, bankd_half: np.ndarray
            ) -> dict[str, np.ndarray]:
    """What each sensor of :data:`_MEASURED` sees, noise-free, on the internal grid."""
    phi = xs[:, K.S_PHI]
    return {
        "ay": aux[:, K.A_AYM],
        "ay_road": aux[:, K.A_AYROAD],
        # the gyro reads the body's roll rate to the horizontal: relative to the road plus
        # the rate at which the road's bank turns under the car
        "roll_rate": xs[:, K.S_PHID] + bankd_half[::2],
        "roll_angle": phi,
        # A yaw gyro rolling with the body reads the yaw rate projected on its axis.
        "yaw_rate": xs[:, K.S_R] * np.cos(phi),
        "speed": xs[:, K.S_VX],
        "steer": sw_half[::2],
    }


def _logged(s: _Settings, truth: dict[str, np.ndarray], xs: np.ndarray, aux: np.ndarray,
            bank_half: np.ndarray) -> dict[str, np.ndarray]:
    """The logger's table at ``fs``: each measured channel through its sensor model (own
    noise stream per channel), then the noise-free readings and further ground truth."""
    decim = s.decim
    cols: dict[str, np.ndarray] = {"t": np.arange(s.n_out) / s.fs}
    for i, ch in enumerate(_MEASURED):
        spec = s.sens.channel(ch)
        rng = np.random.default_rng([int(s.seed), i])
        extra = s.sens.skew if ch == "roll_rate" else 0.0
        cols[ch] = apply_channel(truth[ch], s.h, decim, spec, rng, extra_delay=extra, name=ch)
    for ch in _MEASURED:
        cols[ch + "_true"] = truth[ch][::decim]
    cols["bank_angle_true"] = bank_half[::2][::decim]
    cols["roll_angle_abs_true"] = cols["roll_angle_true"] + cols["bank_angle_true"]
    cols["roll_acc_true"] = aux[::decim, K.A_PHIDD]
    cols["ay_cog_true"] = aux[::decim, K.A_AY]
    cols["sideslip_true"] = np.arctan2(xs[::decim, K.S_VY], xs[::decim, K.S_VX])
    cols["road_wheel_angle_true"] = aux[::decim, K.A_DELTA]
    for j, wheel in enumerate(("fl", "fr", "rl", "rr")):
        cols[f"fz_{wheel}_true"] = aux[::decim, K.A_FZFL + j]
    return cols


def _metadata(s: _Settings, t: np.ndarray, amp: float, amplitude: Any,
              manoeuvre_options: dict[str, Any] | None, bank_profile: Any,
              bank_half: np.ndarray, eq: RollModel, info: dict[str, float]) -> dict[str, Any]:
    """The JSON-serialisable description of the run (:attr:`SimulationRun.meta`)."""
    man = s.man
    return {
        "generator": f"rollid {__version__} simulator",
        "vehicle": s.veh.name,
        "vehicle_source": s.veh.source,
        "vehicle_parameters": s.veh.as_dict(),
        "manoeuvre": man.name,
        "manoeuvre_standard": man.standard,
        "manoeuvre_options": dict(manoeuvre_options or {}),
        "quasi_static": man.quasi_static,
        "speed_kmh": s.speed_kmh,
        "ay_target": s.ay_target if man.scaled and amplitude is None else None,
        "steering_amplitude_rad": amp if man.scaled else None,
        "duration_s": float(t[-1]),
        "fs": s.fs,
        "dt_internal_s": s.h,
        "bank_angle_rad": s.bank,
        "bank_profile": bank_profile is not None,
        "bank_range_rad": [float(bank_half.min()), float(bank_half.max())],
        "imu_position_m": list(s.imu),
        "sensor": s.sens.as_dict(),
        "seed": int(s.seed),
        "equivalent": {"k1": eq.k1, "k2": eq.k2, "k": eq.k, "f_n_Hz": eq.natural_frequency_hz,
                       "zeta": eq.damping_ratio,
                       "roll_gradient_deg_per_g": eq.roll_gradient_deg_per_g},
        **{key: float(val) for key, val in info.items()},
    }


def simulate(
    vehicle: str | Path | VehicleParams = "midsize_sedan",
    manoeuvre: str | Manoeuvre | Any = "paper",
    *,
    speed_kmh: float = 80.0,
    fs: float = 100.0,
    sensor: str | SensorModel = "mems",
    seed: int = 0,
    ay_target: float = 4.0,
    duration: float | None = None,
    bank_angle: float = 0.0,
    bank_profile: Any = None,
    dt: float = DT_INTERNAL,
    amplitude: float | None = None,
    imu_position: tuple[float, float, float] | None = None,
    skew: float | None = None,
    manoeuvre_options: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
) -> SimulationRun:
    """Simulate a test drive of a nonlinear vehicle and log it through a sensor model.

    Parameters
    ----------
    vehicle : built-in name (:func:`list_vehicles`), path of a TOML parameter file, or
        :class:`VehicleParams`.
    manoeuvre : built-in name (:func:`list_manoeuvres`), :class:`Manoeuvre`, or a user
        steering series: (t [s], steering-wheel angle [rad]) pair, (n, 2) array or mapping
        with keys ``t`` and ``steer``.
    speed_kmh : constant test speed [km/h], held by a PI speed controller.
    fs : logger sample rate [Hz].  The internal step is ``dt`` shortened so that an
        integer number of steps fits into one logger sample.
    sensor : preset name (:data:`SENSOR_PRESETS`) or :class:`SensorModel`.
    seed : seed of the sensor noise (and of the random manoeuvre).
    ay_target : steady-state lateral acceleration [m/s²] that sets the steering amplitude;
        negative = to the right (mirror image).  Ignored for user series.
    duration : length [s]; default the manoeuvre's own.
    bank_angle : road bank angle β [rad], positive = right side of the road lower (the
        sense of a positive roll).  The roll angle logged is relative to the road.
    bank_profile : a bank (and crown) that varies along the road: (distance [m], bank
        [rad]) arrays (see :func:`bank_on_grid`), added to ``bank_angle``; the roll gyro
        then reads the body's roll rate to the horizontal, φ̇ + β̇, and the table carries
        ``bank_angle_true`` and ``roll_angle_abs_true`` (roll to the horizontal).
    amplitude : steering-wheel amplitude [rad] to use instead of ``ay_target``.
    imu_position : (x ahead of the sprung CoG, y left, height above ground) [m] of the
        IMU, overriding the vehicle file's ``[logger]``.
    skew : roll-rate delay relative to a_y,m [s], overriding the sensor model's.
    manoeuvre_options : options of the manoeuvre (e.g. ``{"freq_hz": 0.5}``).
    progress : called with a stage name as the work proceeds (for a progress bar).

    The stages, as the physics splits: the checked settings and grid (:func:`_settings`),
    the driver (:func:`_steering`), the vehicle on the road (:func:`_vehicle`), what the
    sensors see (:func:`_sensed`), the logger (:func:`_logged`), and the description
    (:func:`_metadata`).
    """
    say = progress or (lambda stage: None)
    s = _settings(vehicle, manoeuvre, speed_kmh, fs, sensor, seed, ay_target, duration,
                  bank_angle, dt, imu_position, skew)
    say("finding the steering amplitude")
    amp, t_half, sw_half = _steering(s, amplitude, manoeuvre_options)
    say("integrating the vehicle")
    xs, aux, (bank_half, bankd_half, _) = _vehicle(s, sw_half, t_half, bank_profile)
    truth = _sensed(xs, aux, sw_half, bankd_half)
    say("sampling the sensors")
    cols = _logged(s, truth, xs, aux, bank_half)
    t = cols["t"]
    table = pd.DataFrame(cols)
    units = {c: UNITS[c] for c in table.columns}

    eq, info = equivalent_linear(s.veh, imu_height=s.imu[2])
    meta = _metadata(s, t, amp, amplitude, manoeuvre_options, bank_profile, bank_half, eq,
                     info)
    rec_units = {r: units[r] for r in ("t", "ay", "roll_rate", "roll_angle", "speed", "steer",
                                       "yaw_rate")}
    record = Record(t=t, ay=cols["ay"], roll_rate=cols["roll_rate"],
                    roll_angle=cols["roll_angle"], speed=cols["speed"], steer=cols["steer"],
                    yaw_rate=cols["yaw_rate"], ay_frame="body",
                    source=f"simulation:{s.veh.name}/{s.man.name}", units=rec_units, meta=meta)
    internal = {"t": np.arange(s.n_int + 1) * s.h,
                **{ch + "_true": truth[ch] for ch in _MEASURED},
                # the linear fit is of body roll relative to the road, which a_y,m drives
                # on any bank (the bank's g·sin β in a_y,m is a real roll moment, m_s·h·g·sin β)
                "roll_rate_true": xs[:, K.S_PHID],
                "roll_acc_true": aux[:, K.A_PHIDD], "ay_cog_true": aux[:, K.A_AY]}
    meta["ground_truth_fit"] = ground_truth_fit(internal)
    return SimulationRun(record=record, table=table, units=units, equivalent=eq, meta=meta,
                         _truth=internal)
