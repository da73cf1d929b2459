"""The paper's algorithms, pure: arrays and state in, arrays and state out.

Convention shared by every estimator (as ``scipy.signal.lfilter`` with ``zi``):
settings are fixed at construction; ``state = est.initial_state()``;
``out, state = est.process(chunk..., state)``.  Feeding one sample at a time,
chunks of any size or the whole record gives the same numbers.  States are
plain float64 arrays, so they pickle and can cross process boundaries.
"""
