"""Built-in test drives: a nonlinear vehicle, realistic sensors and the ISO manoeuvres.

``simulate(vehicle, manoeuvre, ...)`` returns a :class:`SimulationRun` whose ``record``
feeds the identifiers, whose ``table`` holds every logged and true channel, and whose
``equivalent`` is the vehicle's equivalent linear roll model.  The model is richer than
the roll model being identified (load transfer, Magic-Formula tyres with relaxation,
progressive springs, bump stops, digressive asymmetric dampers), so tests on it are not
circular.  Details: ``docs/simulator.md``.
"""

from .manoeuvres import MANOEUVRES, Manoeuvre, from_series, list_manoeuvres
from .run import SimulationRun, simulate, steering_amplitude
from .sensors import SENSOR_PRESETS, ChannelSensor, SensorModel
from .vehicle import (
                      VehicleParams,
                      equivalent_linear,
                      list_vehicles,
                      load_vehicle,
                      static_roll_angle,
)

__all__ = [
    "MANOEUVRES",
    "SENSOR_PRESETS",
    "ChannelSensor",
    "Manoeuvre",
    "SensorModel",
    "SimulationRun",
    "VehicleParams",
    "equivalent_linear",
    "from_series",
    "list_manoeuvres",
    "list_vehicles",
    "load_vehicle",
    "simulate",
    "static_roll_angle",
    "steering_amplitude",
]
