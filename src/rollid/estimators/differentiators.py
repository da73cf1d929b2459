r"""Causal differentiators for the measured lateral acceleration a_y,m.

Both identifiers of the paper need ``v = du/dt`` of ``u = a_y,m`` (SPEC §4, paper
§5).  Every class here follows the estimator convention of
:mod:`rollid.estimators`::

    d = LevantDifferentiator(dt=0.01)
    state = d.initial_state()            # or d.initial_state(u0=first_sample)
    du, state = d.process(u_chunk, state)
    du = d.differentiate(u)              # whole record from a fresh state

``du[k]`` uses ``u[0..k]`` only (causal) and estimates ``du/dt`` at ``t_k``;
``d.delay_samples`` says how late it is, in samples, so that callers can align a
regression.  Feeding one sample at a time, chunks or the whole record gives
bit-identical numbers.  The state is a small float64 array; ``process`` never
modifies the state passed in and returns a new one.

Which one to use, and the measured noise and delay at 100 Hz and 1 kHz:
``docs/differentiators.md`` and ``docs/benchmarks-differentiators.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.signal import savgol_coeffs, savgol_filter

from rollid.estimators._kernels import differentiators as _k
from rollid.record import InputError, check_signal

__all__ = [
    "DEFAULT_L",
    "Differentiator",
    "FiniteDifference",
    "LevantDifferentiator",
    "SavitzkyGolayDifferentiator",
    "make_differentiator",
    "suggest_L",
]

#: Default Lipschitz bound L on |d²a_y/dt²| [m/s⁴] for LevantDifferentiator(L=None).
#: A lateral-acceleration content of 4 m/s² at 4 Hz (the top of the paper's steering
#: sweep) has |ü| = A·(2πf)² ≈ 2.5e3 m/s⁴; the benchmark
#: (docs/benchmarks-differentiators.md) shows the error is flat in L around this value
#: and grows quickly below it (lost sliding, lag) and slowly above (noise).
DEFAULT_L = 2500.0


def _positive(value: Any, name: str, owner: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, not {value!r}", source=owner) from None
    if not math.isfinite(v) or v <= 0.0:
        raise InputError(f"{name} must be finite and > 0, not {value!r}", source=owner)
    return v


def _fir_delay(c: np.ndarray) -> float:
    """Low-frequency group delay [samples] of y[k] = sum c[n] u[k-n] (c for unit dt).

    A derivative filter exact on ramps has sum c = 0 and -sum n·c = 1; on u = t² it
    returns 2·(t_k - tau) with tau = -1/2·sum n²·c (in samples), so tau is the
    delay at which the filter is exact for quadratics.
    """
    n = np.arange(c.size, dtype=np.float64)
    # Rounded so that an exact 0 (polyorder >= 2) is not reported as -4e-16.
    return round(float(-0.5 * np.sum(n * n * c)), 9) + 0.0


class Differentiator:
    """Common convention; subclasses set ``dt``, ``delay_samples`` and ``_n_state``."""

    dt: float
    delay_samples: float
    _n_state: int

    def initial_state(self, u0: float | None = None) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _run(self, u: np.ndarray, state: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    @property
    def delay(self) -> float:
        """Nominal delay [s] (``delay_samples * dt``)."""
        return self.delay_samples * self.dt

    def _check_u0(self, u0: float | None) -> float | None:
        if u0 is None:
            return None
        try:
            v = float(u0)
        except (TypeError, ValueError):
            raise InputError(f"u0 must be a number or None, not {u0!r}",
                             source=type(self).__name__) from None
        if not math.isfinite(v):
            raise InputError(f"u0 must be finite, not {u0!r}", source=type(self).__name__)
        return v

    def _check_state(self, state: Any) -> np.ndarray:
        # The kernels index the state without bounds checks: a foreign array must
        # never reach them.
        s = np.array(state, dtype=np.float64, copy=True)
        if s.shape != (self._n_state,) or not np.all(np.isfinite(s)):
            raise InputError(f"state must be a finite float64 array of shape "
                             f"({self._n_state},) from initial_state()/process(), "
                             f"got shape {s.shape}", source=type(self).__name__)
        return s

    def process(self, u: Any, state: Any) -> tuple[np.ndarray, np.ndarray]:
        """Differentiate the chunk ``u`` (1-D) continuing from ``state``.

        Returns ``(du, new_state)``; ``state`` itself is left untouched.
        """
        arr = check_signal(u, "u", source=type(self).__name__)
        s = self._check_state(state)
        du = self._run(np.ascontiguousarray(arr), s)
        return du, s

    def differentiate(self, u: Any) -> np.ndarray:
        """Derivative estimate of a whole record, from ``initial_state()``."""
        du, _ = self.process(u, self.initial_state())
        return du


class LevantDifferentiator(Differentiator):
    r"""Levant's first-order robust exact differentiator (super-twisting), sampled.

    Continuous time (Levant 1998, *Automatica* 34(3); Levant 2003, *Int. J.
    Control* 76; paper eqs. 36-41, SPEC §4), with ``ε = u − û`` and ``|ü| ≤ L``::

        dû/dt  = r̂,     r̂ = α·√L·√|ε|·sign(ε) + r1,     dr1/dt = β·L·sign(ε)

    ``r̂`` (``output="r_hat"``) or ``r1`` (``output="r1"``) estimates ``du/dt``;
    α = 1.5, β = 1.1 are Levant's standard gains.  Write ``a = α√L``, ``b = βL``,
    ``h = dt``.

    ``discretization="explicit"`` (forward Euler)::

        ε_k = u_k − û_k,  r̂_k = a·√|ε_k|·sign(ε_k) + r1_k
        û_{k+1} = û_k + h·r̂_k,  r1_{k+1} = r1_k + h·b·sign(ε_k)

    It never slides: ε keeps switching sign and r̂ chatters at the sample rate
    with an amplitude ∝ L·h, even on a constant input.

    ``discretization="implicit"`` (backward Euler with the set-valued sign
    ``s ∈ Sign(ε_{k+1})``, ``Sign(0) = [−1, 1]``; Acary & Brogliato 2010,
    *Syst. Control Lett.* 59; Brogliato, Polyakov & Efimov 2020, *IEEE TAC* 65,
    on the implicit super-twisting algorithm)::

        û_{k+1} = û_k + h·(a·√|ε_{k+1}|·s + r1_{k+1}),  r1_{k+1} = r1_k + h·b·s

    Eliminating û_{k+1} and r1_{k+1} with ε_{k+1} = u_{k+1} − û_{k+1} gives, with
    the predicted error ``p = u_{k+1} − û_k − h·r1_k``::

        ε_{k+1} + (h·a·√|ε_{k+1}| + h²·b)·s = p

    * ``|p| ≤ h²b``: the only solution is ε_{k+1} = 0 with s = p/(h²b) ∈ [−1, 1]
      (sliding).  Then r1_{k+1} = r̂_{k+1} = (u_{k+1} − u_k)/h: in sliding the
      differentiator *is* the two-point difference, for as long as
      |u_{k+1} − 2u_k + u_{k−1}| ≤ β·L·h².
    * ``|p| > h²b``: s = sign(p) and x = √|ε_{k+1}| solves x² + h·a·x − q = 0,
      q = |p| − h²b > 0, so ``x = 2q / (h·a + √(h²a² + 4q))`` (one square root,
      written without cancellation), ε_{k+1} = s·x².

    A constant input is reached after finitely many steps and then gives exactly
    zero, and a ramp exactly its slope; no chattering.  With noise the
    differentiator leaves the sliding set and filters, the more the smaller L.

    ``delay_samples`` is an estimate: 0.5 (the two-point difference it equals in
    sliding).  Out of sliding (noise, ``|ü| > L``) the effective delay is larger:
    see the benchmark.

    ``L=None`` takes :data:`DEFAULT_L` (2500 m/s⁴, a 4 m/s² lateral acceleration
    at 4 Hz); :func:`suggest_L` estimates L from a recorded a_y,m instead.
    The implicit form is the recommended default; Koch & Reichhartinger's discrete
    homogeneous differentiators (Koch & Reichhartinger 2019, *Automatica* 103)
    are an alternative not implemented here.
    """

    _n_state = 3

    def __init__(self, dt: float, L: float | None = None,
                 discretization: str = "implicit", alpha: float = 1.5, beta: float = 1.1,
                 output: str = "r_hat") -> None:
        owner = type(self).__name__
        self.dt = _positive(dt, "dt", owner)
        self.L = DEFAULT_L if L is None else _positive(L, "L", owner)
        self.alpha = _positive(alpha, "alpha", owner)
        self.beta = _positive(beta, "beta", owner)
        if self.beta <= 1.0:
            raise InputError(f"beta must be > 1 (β·L must dominate |ü| ≤ L), not {beta!r}",
                             source=owner)
        if discretization not in ("implicit", "explicit"):
            raise InputError(f"discretization must be 'implicit' or 'explicit', not "
                             f"{discretization!r}", source=owner)
        if output not in ("r_hat", "r1"):
            raise InputError(f"output must be 'r_hat' or 'r1', not {output!r}", source=owner)
        self.discretization = discretization
        self.output = output
        self._a = self.alpha * math.sqrt(self.L)
        self._b = self.beta * self.L
        self.delay_samples = 0.5

    def __repr__(self) -> str:
        return (f"LevantDifferentiator(dt={self.dt!r}, L={self.L!r}, "
                f"discretization={self.discretization!r}, alpha={self.alpha!r}, "
                f"beta={self.beta!r}, output={self.output!r})")

    def initial_state(self, u0: float | None = None) -> np.ndarray:
        """``[û, r1, started]``; with ``u0=None`` the first sample initialises û."""
        v = self._check_u0(u0)
        if v is None:
            return np.zeros(3)
        return np.array([v, 0.0, 1.0])

    def _run(self, u: np.ndarray, state: np.ndarray) -> np.ndarray:
        kern = _k.levant_implicit if self.discretization == "implicit" else _k.levant_explicit
        return kern(u, state, self.dt, self._a, self._b, self.output == "r1")


class _CausalFIR(Differentiator):
    """A derivative FIR ``du[k] = sum_n c[n]·u[k−n]`` with its delay line as state."""

    _c: np.ndarray  # coefficients for unit sample time; du = _c·u / dt

    def _setup(self, c: np.ndarray) -> None:
        self._c = np.ascontiguousarray(c, dtype=np.float64)
        self._n_state = 1 + self._c.size - 1
        self.delay_samples = _fir_delay(self._c)

    @property
    def coefficients(self) -> np.ndarray:
        """FIR taps in 1/s: ``du[k] = sum_n coefficients[n] * u[k − n]``."""
        return self._c / self.dt

    def initial_state(self, u0: float | None = None) -> np.ndarray:
        """``[started, u[k−m], …, u[k−1]]``; the history is ``u0`` (or the first sample)."""
        v = self._check_u0(u0)
        s = np.zeros(self._n_state)
        if v is not None:
            s[0] = 1.0
            s[1:] = v
        return s

    def _run(self, u: np.ndarray, state: np.ndarray) -> np.ndarray:
        return _k.causal_fir_derivative(u, state, self._c, 1.0 / self.dt)


_FD_KINDS = {
    # kind: (taps for unit dt, newest first; sample the number belongs to, relative to k)
    "backward": (np.array([1.0, -1.0]), 0),
    "forward": (np.array([1.0, -1.0]), -1),
    "central": (np.array([0.5, 0.0, -0.5]), -1),
    "backward2": (np.array([1.5, -2.0, 0.5]), 0),
}


class FiniteDifference(_CausalFIR):
    """Plain finite differences, causal (output ``du[k]`` uses ``u[k]`` and earlier).

    ========== ================================ =================== ==============
    kind       du[k]                            is the difference   delay_samples
                                                quotient of sample  (vs t_k)
    ========== ================================ =================== ==============
    backward   (u_k − u_{k−1})/T                k (backward)        0.5
    forward    (u_k − u_{k−1})/T                k−1 (forward)       0.5
    central    (u_k − u_{k−2})/(2T)             k−1 (central)       1
    backward2  (3u_k − 4u_{k−1} + u_{k−2})/(2T) k (2nd order)       0
    ========== ================================ =================== ==============

    ``backward`` and ``forward`` emit the same numbers: a causal forward difference
    of sample k−1 can only be known at time k.  ``attributed_to`` records the
    difference (0 or −1).  For the RLS regressor ``y_k = b1·v_{k−1} + …`` (SPEC §2,
    §7) the ZOH-consistent ``v_{k−1}`` is the forward difference
    ``(u_k − u_{k−1})/T``, i.e. ``du[k]`` of ``kind="forward"``, available at time k.

    ``delay_samples`` always measures ``du[k]`` against ``du/dt(t_k)`` (exact for
    quadratics at ``t_k − delay_samples·T``); ``backward2`` is exact on
    quadratics at t_k and amplifies noise the most.
    """

    def __init__(self, dt: float, kind: str = "backward") -> None:
        owner = type(self).__name__
        self.dt = _positive(dt, "dt", owner)
        if kind not in _FD_KINDS:
            raise InputError(f"kind must be one of {sorted(_FD_KINDS)}, not {kind!r}",
                             source=owner)
        self.kind = kind
        taps, self.attributed_to = _FD_KINDS[kind]
        self._setup(taps)

    def __repr__(self) -> str:
        return f"FiniteDifference(dt={self.dt!r}, kind={self.kind!r})"


class SavitzkyGolayDifferentiator(_CausalFIR):
    r"""Causal (last-point) Savitzky–Golay derivative (Savitzky & Golay 1964, *Anal. Chem.* 36).

    Over the last ``window`` samples ``u_{k−w+1}, …, u_k`` fit a polynomial of
    degree ``polyorder`` by least squares and return its slope at the newest
    sample t_k.  The fit is linear in the data, so it is an FIR::

        du[k] = Σ_{n=0}^{w−1} c_n·u_{k−n}

    with ``c = scipy.signal.savgol_coeffs(w, p, deriv=1, pos=w−1, use="conv")``
    (``pos = w−1`` is the newest sample; ``use="conv"`` orders the taps so that
    ``c_0`` multiplies ``u_k``).  Exact on polynomials of degree ≤ ``polyorder``, so
    for ``polyorder ≥ 2`` the low-frequency delay is 0 and for ``polyorder = 1`` it
    is ``(w − 1)/2`` (a fitted line's slope belongs to the window centre);
    ``delay_samples`` is computed from the taps.  Longer windows and lower orders
    trade noise for delay.  The state is the FIR delay line.
    """

    def __init__(self, dt: float, window: int, polyorder: int = 2) -> None:
        owner = type(self).__name__
        self.dt = _positive(dt, "dt", owner)
        if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 2:
            raise InputError(f"window must be an integer >= 2, not {window!r}", source=owner)
        if (isinstance(polyorder, bool) or not isinstance(polyorder, int | np.integer)
                or not 1 <= polyorder < window):
            raise InputError(f"polyorder must be an integer with 1 <= polyorder < window "
                             f"({window}), not {polyorder!r}", source=owner)
        self.window = int(window)
        self.polyorder = int(polyorder)
        c = savgol_coeffs(self.window, self.polyorder, deriv=1, delta=1.0,
                          pos=self.window - 1, use="conv")
        self._setup(c)

    def __repr__(self) -> str:
        return (f"SavitzkyGolayDifferentiator(dt={self.dt!r}, window={self.window!r}, "
                f"polyorder={self.polyorder!r})")


def suggest_L(u: Any, dt: float, *, window_s: float = 0.1, quantile: float = 0.999,
              margin: float = 1.2) -> float:
    """A robust estimate of the bound L ≥ |ü| [units of u per s²] from a record.

    ``ü`` is taken from a centred Savitzky–Golay fit (cubic, ``window_s`` long, so
    that white measurement noise is smoothed away); L is ``margin`` times its
    ``quantile``-quantile, so isolated spikes (a step input has an unbounded ü) do
    not set it.  Offline helper: pass the record, or its first part, and give the
    result to :class:`LevantDifferentiator`.
    """
    dt = _positive(dt, "dt", "suggest_L")
    arr = check_signal(u, "u", source="suggest_L")
    w = max(5, int(round(window_s / dt)) | 1)
    if arr.size < w:
        raise InputError(f"needs at least {w} samples ({window_s} s), got {arr.size}",
                         source="suggest_L")
    if not 0.0 < quantile <= 1.0:
        raise InputError(f"quantile must be in (0, 1], not {quantile!r}", source="suggest_L")
    margin = _positive(margin, "margin", "suggest_L")
    d2 = savgol_filter(arr, w, 3, deriv=2, delta=dt, mode="interp")
    est = float(np.quantile(np.abs(d2), quantile)) * margin
    # Rounding alone gives |ü| ~ eps·|u|/dt²; anything near that is no curvature.
    if est <= 1e-9 * float(np.max(np.abs(arr))) / (dt * dt):
        raise InputError("the record has no curvature (constant or linear): L cannot be "
                         "estimated; pass L explicitly", source="suggest_L")
    return est


_FACTORY = {
    "levant": lambda dt, **kw: LevantDifferentiator(dt, discretization="implicit", **kw),
    "levant-explicit": lambda dt, **kw: LevantDifferentiator(dt, discretization="explicit",
                                                             **kw),
    "finite-difference": FiniteDifference,
    "savitzky-golay": SavitzkyGolayDifferentiator,
}


def make_differentiator(name: str, dt: float, **kw: Any) -> Differentiator:
    """Build a differentiator by name: ``"levant"`` (implicit), ``"levant-explicit"``,
    ``"finite-difference"`` or ``"savitzky-golay"``; ``kw`` go to its constructor."""
    try:
        ctor = _FACTORY[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown differentiator {name!r}; choose one of "
                         f"{sorted(_FACTORY)}", source="make_differentiator") from None
    return ctor(dt, **kw)
