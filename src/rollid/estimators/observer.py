r"""Method 2: super-twisting sliding-mode observer with uncertainty reconstruction.

Tafner, Reichhartinger & Horn (2012), §4, on the roll model in the coordinates
z1 = φ̇ (measured), z2 = φ̈, u = a_y,m, v = du/dt (eq. 11)::

    ż1 = z2,   ż2 = −k1·z1 − k2·z2 + k·v,        k1 = k̄1 + Δ1,  k2 = k̄2 + Δ2   (10)

with k known and nominal k̄1, k̄2.  Observer (eq. 23), e1 = z1 − ẑ1::

    dẑ1/dt = ẑ2 + κ1·√|e1|·sign(e1)
    dẑ2/dt = −k̄1·z1 − k̄2·ẑ2 + k·v + κ2·sign(e1),    κ1 = 1.5·√Ψ,  κ2 = 1.1·Ψ  (28)

Error dynamics (the paper's printed (25b) has +k̄2·e2; the subtraction gives −)::

    ė1 = e2 − κ1·√|e1|·sign(e1)
    ė2 = Δ(z1, z2) − k̄2·e2 − κ2·sign(e1),    Δ := −Δ1·z1 − Δ2·z2             (25-26)

which reaches e1 = e2 = 0 in finite time when |Δ − k̄2·e2| < Ψ (Davila, Fridman &
Levant 2005; Levant 1998 for the super-twisting gains).  On the sliding set the
equivalent (low-pass filtered) injection equals the uncertainty (30-31)::

    b := lowpass(κ2·sign(e1)) ≈ −Δ1·z1 − Δ2·z2

and the paper solves it at t and t − T_u as a 2×2 system (32-34).

What this implementation changes, and why (measured numbers in ``docs/observer.md``)
-----------------------------------------------------------------------------------
* **No du/dt.**  With w = ẑ2 − k·u the second equation becomes
  dw/dt = −k̄1·z1 − k̄2·(w + k·u) + κ2·sign(e1) and dẑ1/dt = w + k·u + κ1·√|e1|·sign(e1):
  the observer is driven by u itself.  Stepping w by backward Euler is algebraically
  the same as feeding v_i = (u_i − u_{i−1})/T, the exact slope of a first-order-hold
  input; no differentiator, its delay or its noise (``drive="u"``).
* **Implicit discretisation** (Acary & Brogliato 2010): backward Euler with the
  set-valued sign, e1 and sign(e1) taken at the new instant.  With c = 1/(1 + T·k̄2),
  the prediction ẑ2ᵖ = c·(ẑ2 + T·(−k̄1·z1⁺ + k·v⁺)) and q = z1⁺ − ẑ1 − T·ẑ2ᵖ::

      |q| ≤ c·T²·κ2 :  e1⁺ = 0,  s = q/(c·T²·κ2) ∈ [−1, 1]          (exact sliding)
      otherwise     :  s = sign(q),  √|e1⁺| = (−T·κ1 + √(T²κ1² + 4(|q| − c·T²·κ2)))/2

  then ẑ2⁺ = ẑ2ᵖ + c·T·κ2·s and ẑ1⁺ = z1⁺ − e1⁺.  One square root, no chattering for
  any Ψ·T; the explicit Euler step of eq. 23 chatters with amplitude ∝ Ψ·T.
* **Aligned injection.**  The update gives, exactly,
  κ2·s_i = (ẑ2_i − ẑ2_{i−1})/T − k·v_i + k̄1·z1_i + k̄2·ẑ2_i, whose terms belong to the
  instants i − 1 (second difference), i − ½ (v, ẑ2) and i (z1): the identity b ≈ Δ then
  only holds to O(T·k̄).  On the sliding set ẑ2_i = (z1_i − z1_{i−1})/T =: s_{i−½}, and the
  model integrated against the hat function of width 2T around t_n is exact for a
  first-order-hold input::

      (s_{n+½} − s_{n−½})/T = −k1·⟨z1⟩_n − k2·⟨z2⟩_n + k·(u_{n+1} − u_{n−1})/(2T)

  ``align="quartic"`` evaluates every nominal term there, with Numerov's rule
  ⟨z1⟩_n ≈ (z1_{n−1} + 10·z1_n + z1_{n+1})/12 and the 5-point rule
  ⟨z2⟩_n ≈ (13·(s_{n+½} + s_{n−½}) − (s_{n+3/2} + s_{n−3/2}))/24, both O(T⁴), n = i − 2::

      b_n = (s_{n+½} − s_{n−½})/T − k·(v_n + v_{n+1})/2 + k̄1·⟨z1⟩_n + k̄2·⟨z2⟩_n
          = κ2·s_{n+1} + k̄1·(⟨z1⟩_n − z1_{n+1}) + k̄2·(⟨z2⟩_n − ẑ2_{n+1}) − k·(v_n − v_{n+1})/2

  i.e. the equivalent injection with its nominal terms moved to t_n, regressors ⟨z1⟩_n,
  ⟨z2⟩_n (two samples of latency).  ``align="central"`` uses z1_n and
  (s_{n+½} + s_{n−½})/2 (O(T²), one sample). The quartic rule is O(T⁴) only when the
  input really is linear between samples: for a smooth input (a car's a_y) its input
  term (u_{n+1} − u_{n−1})/(2T) = (1 + T²D²/6)·u̇ + O(T⁴) is off by T²/12·u⃛, while its
  other three terms are all (1 + T²D²/12) applied to the exact ones, D = d/dt
  (δ²z1/T² = (1 + T²D²/12)·ż2, Numerov's ⟨z1⟩ = (1 + T²D²/12)·z1, the 5-point ⟨z2⟩ =
  (1 + T²D²/12)·z2, each + O(T⁴)).  ``align="smooth"`` (default) applies that same
  operator to the input term too, by the same 5-point rule on the half-step slopes
  v_m = (u_m − u_{m−1})/T that ⟨z2⟩ uses on s::

      ⟨v⟩_n = (13·(v_n + v_{n+1}) − (v_{n−1} + v_{n+2}))/24 = (1 + T²D²/12)·u̇ + O(T⁴)

  so the whole identity is the model under one operator, exact to O(T⁴) for a smooth
  input (the central rule's terms each carry a different O(T²) error: it biased k1 by
  −0.074 % on the light plant at 100 Hz and by −0.024 % on the coverage benchmark's
  plant, 0.7 of the noise sd there; the smooth rule +0.0003 % and +0.0001 %).
* **Same filter on both sides.**  The low-pass (Butterworth, ``lowpass_hz``) that turns
  the injection into b also filters the regressors, so the linear identity survives
  the filter's delay exactly (``filter_regressors=True``).
* **Least squares instead of one 2×2 solve.**  Δ = argmin Σ λ^(n−i)·(b_i + Δ1·z1f_i +
  Δ2·z2f_i)² by recursive least squares on the regressors (z1f, z2f/ω̄) (``solver="rls"``),
  updated only while ‖(z1f, z2f/ω̄)‖ ≥ ``gate`` so straight driving cannot drift it.
  The paper's delayed 2×2 solve is kept as ``solver="delayed"`` with a guard on the
  row-normalised determinant (the last good solution is held otherwise).

Method 2 is only as good as its prior k: an error in k enters k2 (and the roll angle)
almost one to one, because the regression then explains k·v wrongly.  Pass k from the
vehicle data or from Method 1 (RLS).

References: R. Tafner, M. Reichhartinger, M. Horn, IFAC E-COSM 2012; J. Davila,
L. Fridman, A. Levant, IEEE TAC 50(11) 2005; A. Levant, Automatica 34(3) 1998;
V. Acary, B. Brogliato, Systems & Control Letters 59 (2010) 284-293.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..record import InputError, check_signal
from ..signals import butter
from ..stream import CHUNK, iter_chunks
from ..uncertainty import SMOOTH_HZ, spectral_meat_blocks, spectral_meat_cross_blocks
from ._kernels import observer as _k
from ._settings import FrozenSettings, checked_state

__all__ = [
    "DEFAULT_DAMPING_RATIO",
    "DEFAULT_NATURAL_FREQUENCY_HZ",
    "SlidingModeObserver",
    "auto_psi",
]

#: Nominal roll eigenfrequency of a typical passenger car [Hz] (k̄1 = (2π·1.5)² ≈ 88.8 1/s²).
DEFAULT_NATURAL_FREQUENCY_HZ = 1.5
#: Nominal roll damping ratio of a typical passenger car [-] (k̄2 = 2·0.3·2π·1.5 ≈ 5.65 1/s).
DEFAULT_DAMPING_RATIO = 0.3

_OUT_NAMES = ("k1", "k2", "z1_hat", "z2_hat", "e1", "injection_raw", "injection",
              "z1_reg", "z2_reg", "excited", "sliding")

#: The outputs :meth:`SlidingModeObserver.estimate_covariance` forms the injection
#: regression from.
REGRESSION_OUTPUTS = ("excited", "z1_reg", "z2_reg", "injection")


#: Rate [Hz] at which :meth:`SlidingModeObserver.estimate_covariance` forms the spectral
#: sums of its meat on a faster record: every q-th sample of the regression decimated
#: (:func:`rollid.signals.decimate`, flat to 0.2·``COV_FS``), so that the sums run over
#: a tenth of the samples at 1 kHz.  The regressors are low-passed at the observer's
#: ``lowpass_hz`` (3 Hz by default: their power above 10 Hz is 1e-6 of the whole), and
#: a grid is used only if its flat band is ``COV_BAND`` times that.  100 Hz is Method 1's
#: regression rate, so the cross term with Method 1's k lies on the same grid.
COV_FS = 100.0
COV_BAND = 6.0


class CovarianceRows:
    """What :meth:`SlidingModeObserver.estimate_covariance` reads of a run, gathered chunk
    by chunk as the run goes (``add(outputs)``, in order from the record's first sample):
    the injection regression's sums over every sample — H = Σ w·φ·φᵀ (w the forgetting
    weights), Σ φ·φᵀ, Σ b·φ, Σ b² (b the injection, φ its regressors, zero where the
    sample did not enter) — and on every ``q``-th sample from the first
    (:meth:`SlidingModeObserver._cov_step`) which samples entered, the count of updates
    so far and φ and b, decimated (:func:`rollid.signals.decimate`; as they are when
    q = 1): 4 numbers per grid sample, at 1 kHz 10 MB per hour.  No second run of the
    observer."""

    def __init__(self, obs: SlidingModeObserver, n: int, q: int | None = None) -> None:
        self.q = obs._cov_step() if q is None else int(q)
        self.n = int(n)
        self._om = obs._omega
        self._lam = obs.forgetting
        m = -(-self.n // self.q)
        self.ok = np.zeros(m, bool)
        self.count = np.zeros(m, np.int64)
        self._parts: list[tuple[np.ndarray, ...]] = []
        self._zi: list[np.ndarray | None] = [None, None, None]
        self._rows: tuple[np.ndarray, ...] | None = None
        # Σp0², Σp0·p1, Σp1², Σb·p0, Σb·p1, Σb², H00, H01, H11 (_k.covariance_rows)
        self._sums = np.zeros(9)
        self.n_ok = 0
        self.filled = 0

    def add(self, out: dict[str, Any]) -> None:
        """The outputs of the next chunk of the run."""
        ex, z1, z2, inj = (np.ascontiguousarray(out[name], dtype=float)
                           for name in REGRESSION_OUTPUTS)
        a = self.filled
        m = ex.size
        j0 = -(-a // self.q)                 # the first grid sample in this chunk
        first = j0 * self.q - a
        ng = max(0, -(-(m - first) // self.q))
        p0, p1, b = np.empty(m), np.empty(m), np.empty(m)
        ok = np.empty(ng, np.bool_)
        count = np.empty(ng, np.int64)
        # one compiled pass (rows, flags, counts and sums): numpy's masks, products and
        # λ powers per chunk cost 3× this on a 1 kHz record
        nk = _k.covariance_rows(ex, z1, z2, inj, float(self._om), float(self._lam),
                                int(self.n_ok), int(first), int(self.q), p0, p1, b, ok,
                                count, self._sums)
        self.ok[j0:j0 + ng] = ok
        self.count[j0:j0 + ng] = count
        if self.q == 1:
            self._parts.append((p0, p1, b))
        else:
            self._parts.append(self._decimate((p0, p1, b), final=False))
        self.n_ok += int(nk)
        self.filled = a + m

    @property
    def h(self) -> np.ndarray:
        """H = Σ w·φ·φᵀ so far (w the forgetting weights)."""
        s = self._sums
        return np.array([[s[6], s[7]], [s[7], s[8]]])

    @property
    def _g(self) -> np.ndarray:
        s = self._sums
        return np.array([[s[0], s[1]], [s[1], s[2]]])

    @property
    def _gb(self) -> np.ndarray:
        return self._sums[3:5].copy()

    @property
    def _bb(self) -> float:
        return float(self._sums[5])

    def _decimate(self, xs: tuple[np.ndarray | None, ...], final: bool) -> tuple[np.ndarray, ...]:
        from ..signals import decimate

        out = []
        for j, x in enumerate(xs):
            y, self._zi[j] = decimate(x, self.q, self._zi[j], final=final)
            out.append(y)
        return tuple(out)

    def rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(φ1, φ2, b) on the grid, once the run has ended."""
        if self._rows is None:
            if self.q > 1:
                self._parts.append(self._decimate((None, None, None), final=True))
            self._rows = tuple(np.concatenate([part[j] for part in self._parts])
                               if self._parts else np.zeros(0) for j in range(3))
            self._parts = []
        return self._rows

    def gain(self, dt: float) -> Any:
        """The decimation's amplitude response g(f) [f in Hz] for records at ``dt``, or
        None when q = 1 (no filter)."""
        if self.q == 1:
            return None
        from ..signals import antialias_taps

        h = antialias_taps(self.q)
        half = h.size // 2
        lag = np.arange(1, half + 1)

        def g(f: np.ndarray) -> np.ndarray:
            # the symmetric FIR's zero-phase response, h_0 + 2·Σ h_l·cos(2π·f·l·dt)
            return h[half] + 2.0 * np.cos(2.0 * np.pi * dt * np.outer(f, lag)) @ h[half + 1:]

        return g

    def ss(self, th: np.ndarray) -> float:
        """Σ e² over every sample, e = −b − φᵀ·θ."""
        return float(self._bb + 2.0 * th @ self._gb + th @ self._g @ th)


def auto_psi(k1_nominal: float, k2_nominal: float, *, roll_rate_bound: float = 0.5,
             roll_accel_bound: float | None = None, uncertainty: float = 0.5,
             roll_rate_noise: float = 0.0, dt: float | None = None) -> float:
    """Ψ from nominal values, signal bounds and the roll-rate noise (data-free: causal).

    Model part, eq. 27: |Δ − k̄2·e2| ≤ ρ·(k̄1·Ω1 + k̄2·Ω2) + 2·k̄2·Ω2, with ρ the relative
    uncertainty of the nominal values (|Δi| ≤ ρ·k̄i), Ω1 ≥ |φ̇| [rad/s], Ω2 ≥ |φ̈| [rad/s²]
    and |e2| ≤ 2·Ω2 because |ẑ2| ≤ sup|z2|.  Ω2 defaults to Ω1·2π·4 Hz, the top of the
    paper's sweep; Ω1 = 0.5 rad/s (≈ 29 °/s) covers passenger-car handling.

    Noise part (implicit step only, needs ``dt``): the discrete observer slides exactly
    while the one-step prediction error |q| ≤ c·T²·κ2; on the sliding set q is the second
    difference of the measured roll rate, whose noise has σ·√6.  Requiring 4 of those
    gives Ψ ≥ 4·√6·σ·(1 + T·k̄2)/(1.1·T²).  Losing the sliding mode under noise costs
    accuracy (an observer lag enters the regressors), keeping it costs nothing.
    """
    om2 = roll_rate_bound * 2 * math.pi * 4.0 if roll_accel_bound is None else roll_accel_bound
    psi = (uncertainty * (k1_nominal * roll_rate_bound + k2_nominal * om2)
           + 2.0 * k2_nominal * om2)
    if roll_rate_noise > 0 and dt is not None:
        psi = max(psi, 4.0 * math.sqrt(6.0) * roll_rate_noise * (1.0 + dt * k2_nominal)
                  / (1.1 * dt * dt))
    return psi


def _positive(name: str, val: Any, *, allow_zero: bool = False) -> float:
    try:
        x = float(val)
    except (TypeError, ValueError):
        raise InputError(f"SlidingModeObserver: {name} must be a number, got {val!r}") from None
    ok = math.isfinite(x) and (x >= 0 if allow_zero else x > 0)
    if not ok:
        need = "non-negative" if allow_zero else "positive"
        raise InputError(f"SlidingModeObserver: {name} must be finite and {need}, got {val!r}")
    return x


def _choice(name: str, val: Any, options: tuple[str, ...]) -> str:
    if val not in options:
        raise InputError(f"SlidingModeObserver: {name} must be one of {options}, got {val!r}")
    return val


class SlidingModeObserver(FrozenSettings):
    """Super-twisting observer + uncertainty reconstruction: (a_y,m, φ̇) → (k1, k2).

    Parameters
    ----------
    dt : sample interval [s].
    k : m_s·h_r/J_xs [rad/m], known a priori (from the user or from Method 1).
    k1_nominal, k2_nominal : k̄1 [1/s²], k̄2 [1/s]; default a typical passenger car,
        f_n = 1.5 Hz, ζ = 0.3 (k̄1 ≈ 88.8, k̄2 ≈ 5.65).  With the default solver the
        result does not depend on them as long as the observer slides (Ψ large enough).
    psi : Ψ of eq. 27, sets κ1 = 1.5√Ψ, κ2 = 1.1Ψ.  Default :func:`auto_psi` from the
        nominal values and ``roll_rate_bound`` (causal, data-free); see also
        :meth:`suggest_psi` for an offline pre-pass over a record.
    discretization : "implicit" (backward Euler, set-valued sign; default) or "explicit".
    drive : "u" (observer in w = ẑ2 − k·u, no derivative; default) or "dudt" (eq. 23 as
        printed: v = du/dt, by backward difference or the ``dudt`` passed to process;
        with explicit Euler the previous sample's v is used, as a literal Euler step).
    solver : "rls" (recursive least squares on the injection; default) or "delayed"
        (the paper's 2×2 solve at t and t − T_u).
    align : evaluate the nominal terms of the injection at a common instant: "smooth"
        (= True, default; O(T⁴) for a smooth input, two samples of latency), "central"
        (O(T²), one sample), "quartic" (O(T⁴) for an input linear between samples, two
        samples) or "none" (= False, the bare injection as in eq. 30).
    filter_regressors : pass z1 and ẑ2 through the injection's low-pass too.
    lowpass_hz : cut-off of the Butterworth low-pass making b [Hz]; default 2·f̄_n.
    lowpass_order : its order.
    T_u : delay of the 2×2 solve [s] ("delayed" solver).
    det_min : smallest |sin| of the angle between the two regressors of the 2×2 solve.
    forgetting : RLS forgetting factor λ ∈ (0, 1]; 1 = growing window.
    gate : excitation gate [rad/s] on ‖(z1f, z2f/ω̄)‖; updates only above it.
    warmup : time before the solvers start [s] (observer and filter transients).
    min_excited : RLS estimates are reported (not nan) after this much gated data [s].
    p0 : initial RLS covariance (regressors in rad/s; Δ1 in 1/s²).
    roll_rate_bound, uncertainty, roll_rate_noise : passed to :func:`auto_psi` when ``psi``
        is None (Ω1 [rad/s], ρ [-], σ of the roll-rate noise [rad/s], default 0.2 °/s).
    """

    _noun = "observer"   # in the message that refuses a changed setting

    def __init__(
        self,
        dt: float,
        k: float,
        k1_nominal: float | None = None,
        k2_nominal: float | None = None,
        psi: float | None = None,
        *,
        discretization: str = "implicit",
        drive: str = "u",
        solver: str = "rls",
        align: bool | str = "smooth",
        filter_regressors: bool = True,
        lowpass_hz: float | None = None,
        lowpass_order: int = 2,
        T_u: float = 0.1,
        det_min: float = 0.05,
        forgetting: float = 1.0,
        gate: float = math.radians(0.5),
        warmup: float = 0.2,
        min_excited: float = 0.5,
        p0: float = 1e8,
        roll_rate_bound: float = 0.5,
        uncertainty: float = 0.5,
        roll_rate_noise: float = math.radians(0.2),
    ) -> None:
        self.dt = _positive("dt", dt)
        self.k = _positive("k", k)
        wn = 2 * math.pi * DEFAULT_NATURAL_FREQUENCY_HZ
        self.k1_nominal = (wn * wn if k1_nominal is None
                           else _positive("k1_nominal", k1_nominal))
        self.k2_nominal = (2 * DEFAULT_DAMPING_RATIO * wn if k2_nominal is None
                           else _positive("k2_nominal", k2_nominal, allow_zero=True))
        self.roll_rate_bound = _positive("roll_rate_bound", roll_rate_bound)
        self.uncertainty = _positive("uncertainty", uncertainty, allow_zero=True)
        self.roll_rate_noise = _positive("roll_rate_noise", roll_rate_noise, allow_zero=True)
        self.discretization = _choice("discretization", discretization,
                                      ("implicit", "explicit"))
        # The noise term only helps the implicit step; explicit Euler chatters ∝ Ψ·T.
        noise = self.roll_rate_noise if self.discretization == "implicit" else 0.0
        self.psi = (auto_psi(self.k1_nominal, self.k2_nominal,
                             roll_rate_bound=self.roll_rate_bound, uncertainty=self.uncertainty,
                             roll_rate_noise=noise, dt=self.dt)
                    if psi is None else _positive("psi", psi))
        self.drive = _choice("drive", drive, ("u", "dudt"))
        self.solver = _choice("solver", solver, ("rls", "delayed"))
        if align is True:
            align = "smooth"
        elif align is False:
            align = "none"
        self.align = _choice("align", align, ("none", "central", "quartic", "smooth"))
        self.filter_regressors = bool(filter_regressors)
        fn = math.sqrt(self.k1_nominal) / (2 * math.pi)
        self.lowpass_hz = 2.0 * fn if lowpass_hz is None else _positive("lowpass_hz", lowpass_hz)
        if self.lowpass_hz >= 0.5 / self.dt:
            raise InputError(f"SlidingModeObserver: lowpass_hz must be below the Nyquist "
                             f"frequency {0.5 / self.dt:g} Hz, got {lowpass_hz!r}")
        if not (isinstance(lowpass_order, int | np.integer) and 1 <= lowpass_order <= 8):
            raise InputError(f"SlidingModeObserver: lowpass_order must be an integer in 1..8, "
                             f"got {lowpass_order!r}")
        self.lowpass_order = int(lowpass_order)
        self.T_u = _positive("T_u", T_u)
        if self.T_u < self.dt:
            raise InputError(f"SlidingModeObserver: T_u must be at least dt, got {T_u!r}")
        self.det_min = _positive("det_min", det_min, allow_zero=True)
        self.forgetting = _positive("forgetting", forgetting)
        if self.forgetting > 1.0:
            raise InputError(f"SlidingModeObserver: forgetting must be in (0, 1], "
                             f"got {forgetting!r}")
        self.gate = _positive("gate", gate, allow_zero=True)
        self.warmup = _positive("warmup", warmup, allow_zero=True)
        self.min_excited = _positive("min_excited", min_excited, allow_zero=True)
        self.p0 = _positive("p0", p0)

        self.kappa1 = 1.5 * math.sqrt(self.psi)
        self.kappa2 = 1.1 * self.psi
        self._omega = math.sqrt(self.k1_nominal)
        self._delay = max(1, int(round(self.T_u / self.dt)))
        sos = butter(self.lowpass_order, self.lowpass_hz, fs=1.0 / self.dt)
        # DF-II-T in the kernel assumes a0 = 1 per section, which butter guarantees.
        self._sos = np.ascontiguousarray(sos, dtype=np.float64)
        self._par = self._pack()
        # Ψ, the filter and the packed settings are derived here once: a setting changed
        # later would be silently ignored, so it is refused instead
        self._frozen = True

    # -- presets ------------------------------------------------------------------------
    @classmethod
    def paper(cls, dt: float, k: float, k1_nominal: float | None = None,
              k2_nominal: float | None = None, psi: float | None = None,
              **overrides: Any) -> SlidingModeObserver:
        """The recipe as printed: explicit Euler, v = du/dt fed as in eq. 23, the low-pass
        on the injection only, no alignment, the delayed 2×2 solve (eq. 33) with T_u.

        Kept so the paper's result can be reproduced; it is not accurate at 100 Hz (see
        ``docs/observer.md``).  The gate is off and the determinant guard minimal, since
        the paper only assumes det A ≠ 0.
        """
        settings: dict[str, Any] = dict(discretization="explicit", drive="dudt",
                                        solver="delayed", align=False,
                                        filter_regressors=False, gate=0.0, det_min=1e-3)
        settings.update(overrides)
        return cls(dt, k, k1_nominal, k2_nominal, psi, **settings)

    @staticmethod
    def suggest_psi(roll_rate: Any, dt: float, k1_nominal: float, k2_nominal: float, *,
                    uncertainty: float = 0.5, margin: float = 2.0) -> float:
        """Ψ from the bounds of a whole record (an offline pre-pass, not causal).

        Ω1 = max|φ̇|, Ω2 = max|Δφ̇|/dt (the backward difference, which overstates φ̈ under
        noise and so errs on the safe side), then ``margin`` × :func:`auto_psi`.
        """
        z1 = check_signal(roll_rate, "roll_rate")
        dt = _positive("dt", dt)
        om1 = float(np.max(np.abs(z1))) if z1.size else 0.0
        om2 = float(np.max(np.abs(np.diff(z1)))) / dt if z1.size > 1 else 0.0
        return margin * auto_psi(k1_nominal, k2_nominal, roll_rate_bound=max(om1, 1e-6),
                                 roll_accel_bound=om2, uncertainty=uncertainty)

    # -- convention ---------------------------------------------------------------------
    def _pack(self) -> np.ndarray:
        p = np.zeros(_k.N_PAR)
        p[_k.P_DT] = self.dt
        p[_k.P_K] = self.k
        p[_k.P_K1N] = self.k1_nominal
        p[_k.P_K2N] = self.k2_nominal
        p[_k.P_KAPPA1] = self.kappa1
        p[_k.P_KAPPA2] = self.kappa2
        p[_k.P_IMPLICIT] = self.discretization == "implicit"
        p[_k.P_EXT_V] = 0.0
        p[_k.P_V_LAG] = self.drive == "dudt"
        p[_k.P_RLS] = self.solver == "rls"
        p[_k.P_ALIGN] = ("none", "central", "quartic", "smooth").index(self.align)
        p[_k.P_FILT_REG] = self.filter_regressors
        p[_k.P_LAMBDA] = self.forgetting
        p[_k.P_GATE] = self.gate
        p[_k.P_WARMUP] = max(2.0, round(self.warmup / self.dt))
        p[_k.P_MIN_UPD] = max(2.0, round(self.min_excited / self.dt))
        p[_k.P_DELAY] = self._delay
        p[_k.P_DET_MIN] = self.det_min
        p[_k.P_OMEGA] = self._omega
        p[_k.P_P0] = self.p0
        return p

    def initial_state(self) -> np.ndarray:
        """A fresh state: the observer starts on the first sample it sees."""
        st = np.zeros(_k.state_size(self._sos.shape[0], self._delay))
        st[_k.S_P00] = self.p0
        st[_k.S_P11] = self.p0
        st[_k.S_TAG] = _k.STATE_TAG
        return st

    def check_state(self, state: Any, where: str = "SlidingModeObserver") -> np.ndarray:
        """``state`` as a float64 copy; :class:`~rollid.record.InputError` unless it comes
        from :meth:`initial_state` of an observer like this one (its exact shape — filter
        order and solver delay — and the layout tag, which changes whenever the layout
        does)."""
        return checked_state(state, _k.state_size(self._sos.shape[0], self._delay), _k.S_TAG,
                             _k.STATE_TAG, where, "observer")

    def process(self, ay: Any, roll_rate: Any, state: np.ndarray, *,
                dudt: Any = None) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Feed one chunk of a_y,m [m/s²] and φ̇ [rad/s]; return (outputs, new state).

        Outputs (per sample, float64): ``k1``, ``k2`` (nan until defined), ``z1_hat``,
        ``z2_hat`` (φ̈ estimate), ``e1``, ``injection_raw`` (κ2·s), ``injection``
        (filtered, aligned b that the solver uses; it refers to the previous sample
        with ``align="central"``, to two samples back with "smooth" and "quartic"),
        ``z1_reg``, ``z2_reg`` (its regressors), ``excited`` (gate
        open) and ``sliding`` (1 when e1 = 0 exactly).  ``dudt`` [m/s³] is used only with
        ``drive="dudt"``, e.g. a robust exact differentiator's output; without it v is
        the backward difference of a_y,m.
        """
        u = check_signal(ay, "ay")
        z1 = check_signal(roll_rate, "roll_rate", n=u.size)
        st = self.check_state(state, "SlidingModeObserver.process")
        par = self._par
        if dudt is not None:
            if self.drive != "dudt":
                raise InputError("SlidingModeObserver.process: dudt is only used with "
                                 "drive='dudt'")
            v = check_signal(dudt, "dudt", n=u.size)
            par = par.copy()
            par[_k.P_EXT_V] = 1.0
        else:
            v = u
        # One array per output, written by the kernel in place: no copies of rows (of the
        # chunk's last sample only for final_only()).
        out = tuple(np.empty(self._out_len(u.size)) for _ in _OUT_NAMES)
        _k.observer_process(u, z1, v, par, self._sos, st, out)
        return dict(zip(_OUT_NAMES, out, strict=True)), st

    def final_only(self) -> SlidingModeObserver:
        """This observer with outputs of the chunk's last sample only: each output of
        :meth:`process` is an array of one sample (none for an empty chunk), the states
        bit for bit the same.  For runs whose final (k1, k2) is all that is read
        (``run_chunked(..., last=True)``: the held-out folds, the bootstrap's refits,
        :meth:`k_sensitivity`): ~10 % less CPU at 1 kHz."""
        return self._final_copy()

    def run(self, ay: Any, roll_rate: Any, *, dudt: Any = None) -> dict[str, np.ndarray]:
        """:meth:`process` over a whole record from a fresh state."""
        out, _ = self.process(ay, roll_rate, self.initial_state(), dudt=dudt)
        return out

    def covariance_rows(self, n: int) -> CovarianceRows:
        """An empty :class:`CovarianceRows` for a run of ``n`` samples: feed it every
        chunk's outputs (:meth:`CovarianceRows.add`) and hand it to
        :meth:`estimate_covariance` (``rows=``), and no second run is needed."""
        return CovarianceRows(self, n)

    def _cov_step(self) -> int:
        """Input samples per sample of the covariance's spectral sums (:data:`COV_FS`)."""
        q = max(1, int(math.floor(1.0 / (self.dt * COV_FS) + 1e-9)))
        if q > 1 and 0.2 / (self.dt * q) < COV_BAND * self.lowpass_hz:
            return 1
        return q

    def estimate_covariance(self, ay: Any, roll_rate: Any, out: dict[str, Any], *,
                            k_var: float = 0.0, smooth_hz: float = SMOOTH_HZ,
                            k_influence: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                            rows: CovarianceRows | None = None
                            ) -> tuple[np.ndarray, dict[str, Any]]:
        """Covariance of the final (k1, k2, k) of a whole-record :meth:`run` (``out``),
        and diagnostics.  Only for ``solver="rls"`` (the delayed 2×2 solve is no least
        squares); otherwise nan.

        ``out`` needs ``k1`` and ``k2`` (their last values are the estimate).  The
        regression's outputs (:data:`REGRESSION_OUTPUTS`) are read from ``rows`` (a
        :class:`CovarianceRows` fed by the run that made ``out``), else from ``out`` when
        it holds them over the whole record, else the observer is re-run over ``ay``,
        ``roll_rate`` once in chunks to gather them (none of the four held whole: 116 MB
        per hour at 1 kHz).

        Two parts.  (1) The injection regression: the final Δ = (Δ1, Δ2·ω̄) is the
        weighted least-squares solution of b_i + Δ1·z1f_i + Δ2·z2f_i = residual over the
        excited samples (weights λ^(updates after i)); its covariance is
        H⁻¹·(Σ_f Φ̂_wᴴ·S_e·Φ̂_w)·H⁻¹ with S_e the smoothed spectrum of that residual
        (:func:`rollid.uncertainty.spectral_meat`: the injection is low-passed, so the
        residual is coloured) — the observer's own covariance scaled by its residual.
        H is summed over every sample; on a record faster than :data:`COV_FS` the meat's
        spectral sums run on every q-th sample of the regression decimated
        (:func:`rollid.signals.decimate`), the filter's response divided out, times q²
        (pairs of samples; q for the cross term below): the regressors are low-passed at
        ``lowpass_hz``, so the sum over their band is the sum over all frequencies (the
        regression's sd against the full-rate sums: within 1e-6 on a 1 kHz drive of the
        linear plant, 2e-6 on 1 h at 1 kHz, 6e-4 on the simulated paper drive at 1 kHz
        with MEMS noise — shrinking as 1/grid rate, so the decimator's aliasing of the
        broadband residual; coverage at 1 kHz unchanged), for a tenth of the transforms.
        (2) The prior k: its variance ``k_var`` (e.g. from Method 1's interval) enters
        k1 and k2 through ∂(k1, k2)/∂k = g, taken by re-running the observer at
        k·(1 ± 10⁻³); k's row is k's own.  (3) Their covariance c: k comes from the same
        record, so its error is correlated with the regression's (a two-step estimate:
        Murphy & Topel 1985, J. Bus. Econ. Stat. 3, §3; Newey & McFadden 1994, §6).
        ``k_influence`` = (record sample indices, y, e) of Method 1's
        k − k₀ ≈ Σ y_i·e_i (:meth:`rollid.estimators.rls.RecursiveLeastSquares.
        estimate_covariance`) gives c = D·H⁻¹·E[Σ_j φ_w,j·ε_j·Σ_i y_i·e_i] from the two
        residuals' smoothed cross spectrum (:func:`rollid.uncertainty.
        spectral_meat_cross_blocks`), and cov(k1, k2) = C_reg + g·gᵀ·var(k) + g·cᵀ + c·gᵀ,
        cov((k1, k2), k) = g·var(k) + c.  Without it the parts are added as independent,
        which they are not: on the coverage benchmark's linear plant (calibration seeds
        1000-1199) the observer's k1 sd came out 1.19× its spread with white noise and
        0.80× with a coloured disturbance.
        """
        nan3 = np.full((3, 3), np.nan)
        k1f = float(np.asarray(out["k1"], float)[-1])
        k2f = float(np.asarray(out["k2"], float)[-1])
        diag: dict[str, Any] = {}
        if self.solver != "rls" or not (math.isfinite(k1f) and math.isfinite(k2f)):
            return nan3, diag
        use_k = k_var > 0 and math.isfinite(k_var)
        q = self._cov_step()
        if use_k and k_influence is not None and q > 1:
            ki = np.asarray(k_influence[0])
            if ki.size and np.any(ki % q):
                q = 1       # Method 1's samples off the grid: the full-rate sums
        rows = self._gathered_rows(ay, roll_rate, out, rows, q)
        th = np.array([k1f - self.k1_nominal, (k2f - self.k2_nominal) * self._omega])
        n_ok = rows.n_ok
        diag["n_updates"] = n_ok
        diag["residual_rms"] = math.sqrt(max(rows.ss(th), 0.0) / n_ok) if n_ok else math.nan
        if n_ok < 4:
            return nan3, diag
        try:
            hinv = np.linalg.inv(rows.h)
        except np.linalg.LinAlgError:
            return nan3, diag
        # (1) the injection regression (and its cross term with Method 1's k)
        meat, m_k = self._regression_meat(rows, th, q, smooth_hz,
                                          k_influence if use_k else None)
        cov_th = hinv @ meat @ hinv
        d = np.diag([1.0, 1.0 / self._omega])
        cov = np.zeros((3, 3))
        cov[:2, :2] = d @ cov_th @ d
        diag["sd_regression"] = {"k1": float(math.sqrt(max(cov[0, 0], 0.0))),
                                 "k2": float(math.sqrt(max(cov[1, 1], 0.0)))}
        if use_k:
            # (2) the prior k and (3) its covariance with the regression
            if not self._add_prior_k(cov, diag, ay, roll_rate, k_var,
                                     None if m_k is None else (d @ hinv @ m_k)[:, 0]):
                return nan3, diag
        elif not math.isfinite(k_var):
            return nan3, diag
        return cov, diag

    def _gathered_rows(self, ay: Any, roll_rate: Any, out: dict[str, Any],
                       rows: CovarianceRows | None, q: int) -> CovarianceRows:
        """The regression's rows on the q-grid: those the run gathered when they fit,
        else from ``out`` when it holds them whole, else from a chunked re-run."""
        n = int(np.asarray(ay).size)
        if rows is not None and rows.q == q and rows.filled == n:
            return rows
        rows = CovarianceRows(self, n, q)
        if all(name in out for name in REGRESSION_OUTPUTS):
            # by the chunks a chunked run has (the same sums, to the last bit)
            for a in range(0, n, CHUNK):
                rows.add({name: np.asarray(out[name])[a:a + CHUNK]
                          for name in REGRESSION_OUTPUTS})
        else:
            for _, part, _ in iter_chunks(self, np.asarray(ay, float),
                                          np.asarray(roll_rate, float)):
                rows.add(part)
        return rows

    def _regression_meat(self, rows: CovarianceRows, th: np.ndarray, q: int,
                         smooth_hz: float, k_influence: Any
                         ) -> tuple[np.ndarray, np.ndarray | None]:
        """Part (1): Σ_f Φ̂_wᴴ·S_e·Φ̂_w of the weighted regressors and residual on the
        q-grid (times q², pairs of samples), and with ``k_influence`` the cross sums
        with Method 1's k (times q: a sum over every sample), else None."""
        n_ok = rows.n_ok
        # the regression on the q-grid: weighted regressors and residual, zero where left
        # out (a few MB per hour)
        ok = rows.ok
        p0, p1, b = rows.rows()
        ph = np.zeros((ok.size, 2))
        ph[:, 0] = p0
        ph[:, 1] = p1
        e = -b - ph @ th
        if self.forgetting != 1.0:
            # (on a decimated grid the weights at the grid sample: they change by
            # 1 − λ per update, smooth over the filter's span)
            ph *= np.where(ok, self.forgetting ** (n_ok - rows.count), 0.0)[:, None] \
                if q == 1 else self.forgetting ** (n_ok - rows.count)[:, None]
        m = ok.size
        n_grid = n_ok / q
        gain = rows.gain(self.dt)

        def block(a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
            return ph[a:b], e[a:b]

        m_k = None
        if k_influence is not None:
            ki, ky, ke = (np.asarray(v) for v in k_influence)
            kg = ki // q

            def block_k(a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
                lo, hi = np.searchsorted(kg, [a, b])
                x, r = np.zeros((b - a, 1)), np.zeros(b - a)
                x[kg[lo:hi] - a, 0] = ky[lo:hi]
                r[kg[lo:hi] - a] = ke[lo:hi]
                return x, r

            # the regression's meat and its cross term with k in one pass
            meat, m_k = spectral_meat_cross_blocks(block, block_k, m, 2, 1, self.dt * q,
                                                   n_grid, int(ok[kg].sum()),
                                                   smooth_hz=smooth_hz, gain_a=gain)
            m_k = m_k * q           # a sum over every sample of the observer's: q per point
        else:
            meat = spectral_meat_blocks(block, m, 2, self.dt * q, n_eff=n_grid,
                                        smooth_hz=smooth_hz, gain=gain)
        return meat * float(q * q), m_k   # pairs of samples: q² per pair of grid points

    def _add_prior_k(self, cov: np.ndarray, diag: dict[str, Any], ay: Any, roll_rate: Any,
                     k_var: float, cross: np.ndarray | None) -> bool:
        """Parts (2) and (3), in place: k's variance through g = ∂(k1, k2)/∂k, and the
        cross term c: cov(k1, k2) += g·gᵀ·var(k) + g·cᵀ + c·gᵀ, cov((k1, k2), k) = g·var(k)
        + c.  False when c is not finite."""
        grad = self.k_sensitivity(ay, roll_rate)
        diag["dk1k2_dk"] = grad.tolist()
        if cross is None:
            cross = np.zeros(2)
        else:
            if not np.all(np.isfinite(cross)):
                return False
            diag["k_cross"] = cross.tolist()
        cov[:2, :2] += (np.outer(grad, grad) * k_var + np.outer(grad, cross)
                        + np.outer(cross, grad))
        cov[:2, 2] = cov[2, :2] = grad * k_var + cross
        cov[2, 2] = k_var
        return True

    def k_sensitivity(self, ay: Any, roll_rate: Any, rel: float = 1e-3) -> np.ndarray:
        """∂(k1, k2)/∂k of the final estimate, by central differences (two more runs)."""
        settings = {name: getattr(self, name) for name in (
            "k1_nominal", "k2_nominal", "psi", "discretization", "drive", "solver", "align",
            "filter_regressors", "lowpass_hz", "lowpass_order", "T_u", "det_min",
            "forgetting", "gate", "warmup", "min_excited", "p0")}
        from ..stream import run_chunked

        ends = []
        for sgn in (1.0, -1.0):
            # only the final (k1, k2) is needed: in chunks, keeping no per-sample output
            # (a whole-record run holds all eleven of them: ~1 GB per hour at 1 kHz)
            obs = SlidingModeObserver(self.dt, self.k * (1.0 + sgn * rel),
                                      **settings).final_only()
            kept, _ = run_chunked(obs, np.asarray(ay, float), np.asarray(roll_rate, float),
                                  ("k1", "k2"), last=True)
            ends.append(np.array([kept["k1"], kept["k2"]], float))
        return (ends[0] - ends[1]) / (2.0 * rel * self.k)

    def __repr__(self) -> str:
        return (f"SlidingModeObserver(dt={self.dt!r}, k={self.k!r}, "
                f"k1_nominal={self.k1_nominal:.6g}, k2_nominal={self.k2_nominal:.6g}, "
                f"psi={self.psi:.6g}, discretization={self.discretization!r}, "
                f"drive={self.drive!r}, solver={self.solver!r}, align={self.align}, "
                f"filter_regressors={self.filter_regressors}, "
                f"lowpass_hz={self.lowpass_hz:.6g})")
