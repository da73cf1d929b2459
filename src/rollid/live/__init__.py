"""Online identification in the car: CAN frames in, roll-model estimates out.

An outer layer like :mod:`rollid.io`: it depends on the core (estimators, model,
identifiability) and on python-can / cantools; the core knows nothing of it.

- :mod:`.dbc` — which DBC signal is which role, units to SI;
- :mod:`.align` — asynchronous frames onto the estimators' uniform time base;
- :mod:`.streams` — one-sample steps of the core estimators;
- :mod:`.engine` — :class:`LiveEstimator`: both methods, timeouts, snapshots, checkpoints;
- :mod:`.session` — decoding, output clock, publishing, the run loop;
- :mod:`.display` — the rich live table.
"""

from .engine import LiveEstimator, LiveSettings
from .session import LiveSession, run_session

__all__ = ["LiveEstimator", "LiveSession", "LiveSettings", "run_session"]
