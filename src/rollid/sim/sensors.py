"""What a logger in the car records: sensor models applied to the simulated truth.

Each channel passes, in this order (what a real sensor chain does):

1. band-limiting: a causal Butterworth low pass of the given order and −3 dB cut-off,
   run at the simulator's internal rate (so it also acts as the anti-alias filter);
2. latency: a pure delay (plus the channel skew for the roll rate), by linear
   interpolation on the internal grid;
3. sampling at the logger rate ``fs``;
4. scale-factor error, bias, white noise (RMS per logged sample) and quantisation
   (rounding to a multiple of the resolution).

Presets (:data:`SENSOR_PRESETS`) are typical of a sensor class, not of a product; the
numbers and their reasoning are in ``docs/simulator.md``.  All values are SI
(m/s², rad/s, rad, m/s, s, Hz).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import scipy.signal

from ..record import InputError

__all__ = ["CHANNELS", "SENSOR_PRESETS", "ChannelSensor", "SensorModel", "apply_channel",
           "get_sensor"]

_DEG = math.pi / 180.0
#: The channels a sensor model covers (ay_road uses the ay settings, with its own noise).
CHANNELS = ("ay", "roll_rate", "yaw_rate", "speed", "steer", "roll_angle")


@dataclass(frozen=True)
class ChannelSensor:
    """Error model of one logged channel (SI units of that channel).

    noise : white-noise RMS per logged sample; bias : constant offset; scale_error :
    relative gain error (0.01 = reads 1 % high); resolution : quantisation step, 0 = none;
    bandwidth : −3 dB cut-off of the Butterworth low pass [Hz], 0 = none; filter_order :
    its order; latency : pure delay [s].
    """

    noise: float = 0.0
    bias: float = 0.0
    scale_error: float = 0.0
    resolution: float = 0.0
    bandwidth: float = 0.0
    filter_order: int = 2
    latency: float = 0.0

    def check(self, where: str) -> None:
        """Raise :class:`InputError` for a negative or non-finite setting."""
        for name in ("noise", "resolution", "bandwidth", "latency"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise InputError(f"sensor setting '{where}.{name}' must be a finite number >= 0, "
                                 f"got {val!r}")
        for name in ("bias", "scale_error"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"sensor setting '{where}.{name}' must be finite")
        if not (isinstance(self.filter_order, int) and 1 <= self.filter_order <= 8):
            raise InputError(f"sensor setting '{where}.filter_order' must be an integer 1..8, "
                             f"got {self.filter_order!r}")


@dataclass(frozen=True)
class SensorModel:
    """The logger: one :class:`ChannelSensor` per channel, plus the roll-rate skew.

    skew : extra delay of the roll rate relative to a_y,m [s] (unsynchronised CAN
    messages or two separate sensors); positive = roll rate arrives late.
    """

    name: str = "custom"
    ay: ChannelSensor = field(default_factory=ChannelSensor)
    roll_rate: ChannelSensor = field(default_factory=ChannelSensor)
    yaw_rate: ChannelSensor = field(default_factory=ChannelSensor)
    speed: ChannelSensor = field(default_factory=ChannelSensor)
    steer: ChannelSensor = field(default_factory=ChannelSensor)
    roll_angle: ChannelSensor = field(default_factory=ChannelSensor)
    skew: float = 0.0
    description: str = ""

    def channel(self, name: str) -> ChannelSensor:
        """The settings of one channel (``ay_road`` shares those of ``ay``)."""
        return self.ay if name == "ay_road" else getattr(self, name)

    def with_channel(self, name: str, **changes: Any) -> SensorModel:
        """A copy with some settings of one channel changed."""
        if name not in CHANNELS:
            raise InputError(f"unknown sensor channel {name!r}; channels are "
                             f"{', '.join(CHANNELS)}")
        return replace(self, **{name: replace(getattr(self, name), **changes)})

    def with_(self, **changes: Any) -> SensorModel:
        """A copy with top-level fields changed (e.g. ``skew=0.005``)."""
        return replace(self, **changes)

    def check(self) -> None:
        """Raise :class:`InputError` for any invalid setting."""
        for ch in CHANNELS:
            self.channel(ch).check(ch)
        if not math.isfinite(self.skew):
            raise InputError("sensor setting 'skew' must be finite")

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable settings."""
        return asdict(self)


def _mems() -> SensorModel:
    # Automotive-grade MEMS IMU on the vehicle CAN (the class of an ESC sensor cluster).
    gyro = ChannelSensor(noise=0.1 * _DEG, bias=0.2 * _DEG, resolution=0.02 * _DEG,
                         bandwidth=30.0, filter_order=2, latency=0.010)
    return SensorModel(
        name="mems",
        ay=ChannelSensor(noise=0.02, bias=0.05, resolution=0.01, bandwidth=30.0,
                         filter_order=2, latency=0.010),
        roll_rate=gyro,
        yaw_rate=gyro,
        speed=ChannelSensor(noise=0.02, scale_error=0.005, resolution=0.01 / 3.6,
                            bandwidth=10.0, latency=0.020),
        steer=ChannelSensor(resolution=0.1 * _DEG, bias=0.5 * _DEG, latency=0.010),
        roll_angle=ChannelSensor(),
        description="automotive-grade MEMS IMU on CAN: 0.02 m/s², 0.1 °/s RMS noise, "
                    "30 Hz band, 10 ms latency; reference roll angle ideal",
    )


def _ins() -> SensorModel:
    # Survey-grade GNSS/INS used as a vehicle-dynamics reference (fibre-optic gyros).
    gyro = ChannelSensor(noise=0.01 * _DEG, bias=0.002 * _DEG, resolution=0.001 * _DEG,
                         bandwidth=50.0, filter_order=2, latency=0.002)
    return SensorModel(
        name="ins",
        ay=ChannelSensor(noise=0.005, bias=0.01, resolution=0.0001, bandwidth=50.0,
                         filter_order=2, latency=0.002),
        roll_rate=gyro,
        yaw_rate=gyro,
        speed=ChannelSensor(noise=0.01, resolution=0.001, bandwidth=50.0, latency=0.002),
        steer=ChannelSensor(resolution=0.01 * _DEG, latency=0.002),
        roll_angle=ChannelSensor(noise=0.005 * _DEG, resolution=0.001 * _DEG, latency=0.002),
        description="survey-grade GNSS/INS: 0.005 m/s², 0.01 °/s RMS noise, 50 Hz band, "
                    "2 ms latency; roll angle 0.005° RMS",
    )


#: Built-in sensor presets: "ideal" (the truth, sampled), "mems", "ins".
SENSOR_PRESETS: dict[str, SensorModel] = {
    "ideal": SensorModel(name="ideal", description="noise-free, no filter, no delay"),
    "mems": _mems(),
    "ins": _ins(),
}


def get_sensor(sensor: str | SensorModel) -> SensorModel:
    """A preset by name, or the given :class:`SensorModel`, checked."""
    if isinstance(sensor, SensorModel):
        sensor.check()
        return sensor
    if sensor not in SENSOR_PRESETS:
        raise InputError(f"unknown sensor preset {sensor!r}; presets are "
                         f"{', '.join(SENSOR_PRESETS)}")
    return SENSOR_PRESETS[sensor]


def apply_channel(x: np.ndarray, dt: float, decim: int, spec: ChannelSensor,
                  rng: np.random.Generator, *, extra_delay: float = 0.0,
                  name: str = "signal") -> np.ndarray:
    """Logged samples of one channel from its truth ``x`` on the internal grid (step ``dt``).

    Returns ``x`` filtered, delayed by ``spec.latency + extra_delay``, taken every
    ``decim``-th internal sample, then scaled, offset, noised and quantised.
    """
    y = np.asarray(x, dtype=np.float64)
    if spec.bandwidth > 0:
        nyq = 0.5 / dt
        if spec.bandwidth >= 0.9 * nyq:
            raise InputError(f"sensor setting '{name}.bandwidth' = {spec.bandwidth:g} Hz is too "
                             f"close to the internal Nyquist rate {nyq:g} Hz; lower it or the "
                             "integration step")
        sos = scipy.signal.butter(spec.filter_order, spec.bandwidth, fs=1.0 / dt, output="sos")
        # Start the filter in steady state at the first value: a logger switched on
        # long before the drive, not a step from zero.
        zi = scipy.signal.sosfilt_zi(sos) * y[0]
        y, _ = scipy.signal.sosfilt(sos, y, zi=zi)
    delay = spec.latency + extra_delay
    n_out = (y.size - 1) // decim + 1
    idx = np.arange(n_out) * decim
    if delay != 0.0:
        tq = idx * dt - delay
        # Before the first sample the sensor holds its initial value (np.interp clamps).
        out = np.interp(tq, np.arange(y.size) * dt, y)
    else:
        out = y[idx].copy()
    out = out * (1.0 + spec.scale_error) + spec.bias
    if spec.noise > 0:
        out = out + rng.normal(0.0, spec.noise, n_out)
    if spec.resolution > 0:
        out = np.round(out / spec.resolution) * spec.resolution
    return out
