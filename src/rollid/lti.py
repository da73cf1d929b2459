"""The one LTI core: exact discretisation and simulation of the roll model.

Ground floor, beside :mod:`rollid.model` and :mod:`rollid.record`: no I/O, nothing from
the layers above. For ẋ = A·x + B·u with x = [φ, φ̇], A = [[0, 1], [−k1, −k2]], B = [0, k]
and an input linear between samples (first-order hold, FOH), one step is::

    x[k+1] = Φ·x[k] + Γ0·u[k] + Γ1·(u[k+1] − u[k])

with Φ, Γ0, Γ1 read off the exponential of the augmented matrix (Van Loan 1978)::

    exp([[A·h, B·h, 0], [0, 0, 1], [0, 0, 0]]) = [[Φ, Γ0, Γ1], [0, 1, 1], [0, 0, 1]]

Γ0 alone is the zero-order-hold (ZOH) input matrix. The exponential is computed by
scaling and squaring of a Taylor series (compiled, so the estimators can rebuild the step
inside their loops whenever an estimate moves). It never divides by k1, by a pole
difference or by a frequency, so it holds for every k1 ≥ 0 — real, repeated or complex
poles, an integrator (k1 = 0) or a double integrator (k1 = k2 = 0) alike — where a
closed form in the poles loses all its digits as k1 → 0.

Every simulation of the roll model goes through here: :meth:`RollModel.simulate`
(fitting, the offline roll angle), the fusion filter, the online roll angle of both
methods (:func:`varying_simulate` and the RLS kernel's own step, :func:`foh_step`), and
the ZOH transfer function the RLS regression starts from (:func:`zoh_transfer`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .errors import InputError

#: Taylor terms after scaling ‖M‖∞ ≤ 1/4: the first term left out is below 1e-20.
_TAYLOR_TERMS = 14
#: Relative parameter change that makes :func:`varying_simulate` rebuild its step.
REBUILD_REL = 1e-6


@nb.njit(cache=True)
def foh_coefficients(k1, k2, k, h, buf):  # pragma: no cover - compiled
    """First-order-hold step of the roll model over ``h`` [s] into ``buf[0:8]``.

    buf[0:4] = Φ (row-major), buf[4:6] = Γ0, buf[6:8] = Γ1 (see the module docstring).
    Valid for any finite k1, k2, k and h > 0.

    The augmented matrix M is scaled by 2^-s to ‖M‖∞ ≤ 1/4, exponentiated by its Taylor
    series and squared back s times. Only the top two rows [Φ | Γ0 Γ1] are carried: the
    bottom rows of exp(M/2^s) are [[1, σ], [0, 1]] with σ = 2^-s, and the top rows of a
    product depend on the top rows of its left factor alone, which keeps this cheap enough
    to run at every update of an estimator.
    """
    # ‖M‖∞ (max row sum of [[0, h, 0, 0], [−k1h, −k2h, kh, 0], [0, 0, 0, 1], 0])
    nrm = max(abs(h), abs(k1 * h) + abs(k2 * h) + abs(k * h), 1.0)
    s = 0
    while nrm > 0.25:
        nrm *= 0.5
        s += 1
    sc = 0.5 ** s
    m01 = h * sc
    m10 = -k1 * h * sc
    m11 = -k2 * h * sc
    m12 = k * h * sc
    m23 = sc
    # top rows of the current Taylor term (j = 0: [I | 0]) and of the running sum
    t00, t01, t02, t03 = 1.0, 0.0, 0.0, 0.0
    t10, t11, t12, t13 = 0.0, 1.0, 0.0, 0.0
    e00, e01, e02, e03 = 1.0, 0.0, 0.0, 0.0
    e10, e11, e12, e13 = 0.0, 1.0, 0.0, 0.0
    # (t·M)[r, :] = [t[r,1]·m10, t[r,0]·m01 + t[r,1]·m11, t[r,1]·m12, t[r,2]·m23]: the only
    # non-zeros of M are m01, m10, m11, m12 and m23
    for j in range(1, _TAYLOR_TERMS + 1):
        inv = 1.0 / j
        n00 = t01 * m10 * inv
        n01 = (t00 * m01 + t01 * m11) * inv
        n02 = t01 * m12 * inv
        n03 = t02 * m23 * inv
        n10 = t11 * m10 * inv
        n11 = (t10 * m01 + t11 * m11) * inv
        n12 = t11 * m12 * inv
        n13 = t12 * m23 * inv
        t00, t01, t02, t03 = n00, n01, n02, n03
        t10, t11, t12, t13 = n10, n11, n12, n13
        e00 += t00
        e01 += t01
        e02 += t02
        e03 += t03
        e10 += t10
        e11 += t11
        e12 += t12
        e13 += t13
    # square back: [P Q; 0 R]² = [P², P·Q + Q·R; 0, R²] with R = [[1, σ], [0, 1]]
    sig = sc
    for _ in range(s):
        p00 = e00 * e00 + e01 * e10
        p01 = e00 * e01 + e01 * e11
        p10 = e10 * e00 + e11 * e10
        p11 = e10 * e01 + e11 * e11
        # P·Q
        q02 = e00 * e02 + e01 * e12
        q03 = e00 * e03 + e01 * e13
        q12 = e10 * e02 + e11 * e12
        q13 = e10 * e03 + e11 * e13
        # + Q·R: column 2 unchanged, column 3 gains σ·column 2
        q03 += e03 + sig * e02
        q13 += e13 + sig * e12
        q02 += e02
        q12 += e12
        e00, e01, e10, e11 = p00, p01, p10, p11
        e02, e03, e12, e13 = q02, q03, q12, q13
        sig *= 2.0
    buf[0] = e00
    buf[1] = e01
    buf[2] = e10
    buf[3] = e11
    buf[4] = e02
    buf[5] = e12
    buf[6] = e03
    buf[7] = e13


@nb.njit(inline="always")
def foh_step(buf, a, b, u0, du):  # pragma: no cover - compiled
    """One FOH step from (φ, φ̇) = (a, b) with input u0 at the start and u0 + du at the end."""
    na = buf[0] * a + buf[1] * b + buf[4] * u0 + buf[6] * du
    nb_ = buf[2] * a + buf[3] * b + buf[5] * u0 + buf[7] * du
    return na, nb_


@nb.njit(inline="always")
def foh_advance(c0, c1, c2, c3, c4, c5, c6, c7, a, b, u0, du):  # pragma: no cover - compiled
    """:func:`foh_step` with the step's entries as scalars (registers in a kernel's loop):
    the state, or any response of the same dynamics (the skew's response to du)."""
    return c0 * a + c1 * b + c4 * u0 + c6 * du, c2 * a + c3 * b + c5 * u0 + c7 * du


@nb.njit(inline="always")
def foh_sens_advance(c0, c1, c2, c3, d, p, q, a, b, u0, du):  # pragma: no cover - compiled
    """One step of a sensitivity (p, q) = ∂(φ, φ̇)/∂θ_j of the FOH recursion, from the
    state (a, b) before the step:  s ← Φ·s + ∂Φ_j·x + ∂Γ0_j·u0 + ∂Γ1_j·du,  with
    ``d`` = ∂(Φ, Γ0, Γ1)/∂θ_j in :func:`foh_coefficients`' layout."""
    return (c0 * p + c1 * q + d[0] * a + d[1] * b + d[4] * u0 + d[6] * du,
            c2 * p + c3 * q + d[2] * a + d[3] * b + d[5] * u0 + d[7] * du)


#: Below this the free responses are set to zero: their products would be denormal
#: numbers (about 100× slower to compute with).
FREE_TINY = 1e-150


@nb.njit(inline="always")
def free_advance(c0, c1, c2, c3, f00, f10, f01, f11):  # pragma: no cover - compiled
    """One step of the free responses Φ^i·e_0 = (f00, f10) and Φ^i·e_1 = (f01, f11)
    (the sensitivities to the initial state); once they have decayed below
    :data:`FREE_TINY` they are exact zeros and the last value returned is False (the
    caller may stop stepping them)."""
    g00 = c0 * f00 + c1 * f10
    g10 = c2 * f00 + c3 * f10
    g01 = c0 * f01 + c1 * f11
    g11 = c2 * f01 + c3 * f11
    if abs(g00) + abs(g10) + abs(g01) + abs(g11) < FREE_TINY:
        return 0.0, 0.0, 0.0, 0.0, False
    return g00, g10, g01, g11, True


@nb.njit(cache=True)
def foh_simulate(buf, u, x0):  # pragma: no cover - compiled
    """States (n, 2) of the FOH recursion with the step in ``buf``; x[0] = x0."""
    n = u.shape[0]
    x = np.empty((n, 2))
    a = x0[0]
    b = x0[1]
    x[0, 0] = a
    x[0, 1] = b
    for i in range(n - 1):
        a, b = foh_step(buf, a, b, u[i], u[i + 1] - u[i])
        x[i + 1, 0] = a
        x[i + 1, 1] = b
    return x


@nb.njit(cache=True)
def varying_simulate(u, k1h, k2h, kh, h, x0, prior):  # pragma: no cover - compiled
    """Roll angle and rate driven by u with parameters that change over time.

    Sample i → i+1 uses the last finite, stable (k1, k2, k) seen up to sample i
    (causal); before any, ``prior`` = (k1, k2, k).  Returns x (n, 2).

    The step is rebuilt only when a parameter has moved by more than ``REBUILD_REL``
    of its value since the last rebuild: a converged estimate creeps by far less per
    sample, and rebuilding at every sample of a 1 kHz record would cost more than the
    simulation itself.
    """
    return varying_simulate_from(u, k1h, k2h, kh, h, x0, prior)[0]


@nb.njit(cache=True)
def varying_simulate_from(u, k1h, k2h, kh, h, x0, step):  # pragma: no cover - compiled
    """:func:`varying_simulate` from the step's parameters ``step`` = (k1, k2, k) in use
    (the prior at the start); returns x (n, 2) and the step's parameters after the last
    sample, so that a record simulated in chunks (each starting at the previous chunk's
    last sample, state and step) gives the same numbers as one call."""
    n = u.shape[0]
    x = np.empty((n, 2))
    buf = np.empty(8)
    c1 = step[0]
    c2 = step[1]
    ck = step[2]
    foh_coefficients(c1, c2, ck, h, buf)
    a = x0[0]
    b = x0[1]
    x[0, 0] = a
    x[0, 1] = b
    for i in range(n - 1):
        p1 = k1h[i]
        p2 = k2h[i]
        pk = kh[i]
        if p1 > 0.0 and p2 > 0.0 and math.isfinite(pk) and (
                abs(p1 - c1) > REBUILD_REL * c1 or abs(p2 - c2) > REBUILD_REL * c2
                or abs(pk - ck) > REBUILD_REL * abs(ck)):
            c1 = p1
            c2 = p2
            ck = pk
            foh_coefficients(c1, c2, ck, h, buf)
        a, b = foh_step(buf, a, b, u[i], u[i + 1] - u[i])
        x[i + 1, 0] = a
        x[i + 1, 1] = b
    out = np.empty(3)
    out[0] = c1
    out[1] = c2
    out[2] = ck
    return x, out


@nb.njit(cache=True)
def foh_moments(c, dc, u, x0, s0, du, xs0, y, w, sens, skew):  # pragma: no cover - compiled
    """The normal equations of an output-error fit of φ̇, without any n-row array.

    Runs the FOH recursion of :func:`foh_simulate` (step ``c``, input ``u``, x[0] = x0)
    and, with ``sens``, its sensitivities to (k1, k2, k) (``dc`` = ∂c/∂θ (3, 8), initial
    sensitivities ``s0`` (3, 2); as :func:`rollid.estimators._kernels.oe.oe_simulate`),
    with ``skew`` the response to ``du`` (x[0] = xs0: the sensitivity to a shift of the
    input).  On the samples where ``w`` is true, with r = φ̇ − y and v = (∂φ̇/∂k1,
    ∂φ̇/∂k2, ∂φ̇/∂k, skew response), it sums G = Σ v·vᵀ (4, 4), h = Σ v·r (4,),
    Σ r² and Σ r·y.  Entries of parameters not asked for stay zero.
    """
    n = u.shape[0]
    c0, c1, c2, c3, c4, c5, c6, c7 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    a = x0[0]
    b = x0[1]
    # the sensitivity states (p_j, q_j) = ∂(φ, φ̇)/∂θ_j and the skew response (za, zb),
    # all scalars: registers, not a small array indexed in the loop
    p0, q0, p1, q1, p2, q2 = s0[0, 0], s0[0, 1], s0[1, 0], s0[1, 1], s0[2, 0], s0[2, 1]
    za = xs0[0]
    zb = xs0[1]
    g00 = g01 = g02 = g03 = g11 = g12 = g13 = g22 = g23 = g33 = 0.0
    h0 = h1 = h2 = h3 = 0.0
    rr = 0.0
    ry = 0.0
    d0, d1, d2 = dc[0], dc[1], dc[2]
    for i in range(n):
        if w[i]:
            yi = y[i]
            r = b - yi
            rr += r * r
            ry += r * yi
            if sens:
                h0 += q0 * r
                h1 += q1 * r
                h2 += q2 * r
                g00 += q0 * q0
                g01 += q0 * q1
                g02 += q0 * q2
                g11 += q1 * q1
                g12 += q1 * q2
                g22 += q2 * q2
                if skew:
                    g03 += q0 * zb
                    g13 += q1 * zb
                    g23 += q2 * zb
            if skew:
                h3 += zb * r
                g33 += zb * zb
        if i == n - 1:
            break
        ui = u[i]
        dui = u[i + 1] - ui
        if sens:
            p0, q0 = foh_sens_advance(c0, c1, c2, c3, d0, p0, q0, a, b, ui, dui)
            p1, q1 = foh_sens_advance(c0, c1, c2, c3, d1, p1, q1, a, b, ui, dui)
            p2, q2 = foh_sens_advance(c0, c1, c2, c3, d2, p2, q2, a, b, ui, dui)
        if skew:
            di = du[i]
            za, zb = foh_advance(c0, c1, c2, c3, c4, c5, c6, c7, za, zb, di, du[i + 1] - di)
        a, b = foh_advance(c0, c1, c2, c3, c4, c5, c6, c7, a, b, ui, dui)
    g = np.empty((4, 4))
    g[0, 0], g[0, 1], g[0, 2], g[0, 3] = g00, g01, g02, g03
    g[1, 1], g[1, 2], g[1, 3] = g11, g12, g13
    g[2, 2], g[2, 3] = g22, g23
    g[3, 3] = g33
    for i in range(4):
        for j in range(i):
            g[i, j] = g[j, i]
    h = np.empty(4)
    h[0], h[1], h[2], h[3] = h0, h1, h2, h3
    return g, h, rr, ry


def compress_normal_equations(gram: np.ndarray, grad: np.ndarray, rr: float
                              ) -> tuple[np.ndarray, np.ndarray]:
    """(f, J) with p + 1 rows standing for n residual rows r and their Jacobian jac
    (n × p), given by gram = jacᵀjac, grad = jacᵀr and rr = |r|²: J = [R; 0] with
    RᵀR = gram, f = [z; ρ] with Rᵀz = grad and ρ² = |r|² − |z|².  Then |f|² = |r|²,
    Jᵀf = jacᵀr and |f + J·s|² = |r + jac·s|² for every step s: a trust-region solver
    takes the same steps on (f, J) as on (r, jac) (to rounding), but on a (p + 1) × p
    problem.  R is the Cholesky factor of the column-normalised Gram matrix, scaled
    back; where that matrix is singular or nearly so, its eigen-decomposition (the
    least-norm z in its range)."""
    import scipy.linalg

    p = gram.shape[0]
    d = np.sqrt(np.maximum(np.diag(gram), 0.0))
    d = np.where(d > 0, d, 1.0)
    gs = gram / np.outer(d, d)
    R = None
    if np.all(np.isfinite(gs)):
        ev, vec = np.linalg.eigh(gs)
        if ev[0] > 1e-10 * ev[-1]:
            try:
                R = np.linalg.cholesky(gs).T * d
                z = scipy.linalg.solve_triangular(R, grad, trans="T")
            except np.linalg.LinAlgError:
                R = None
        if R is None:
            keep = ev > 1e-14 * max(ev[-1], 0.0)
            sq = np.sqrt(np.where(keep, ev, 0.0))
            R = (sq[:, None] * vec.T) * d
            z = np.where(keep, vec.T @ (grad / d) / np.where(keep, sq, 1.0), 0.0)
    else:
        R, z = np.full((p, p), np.nan), np.full(p, np.nan)
    f = np.empty(p + 1)
    f[:p] = z
    f[p] = math.sqrt(max(rr - float(z @ z), 0.0)) if math.isfinite(rr) else math.nan
    J = np.zeros((p + 1, p))
    J[:p] = R
    return f, J


# -- numpy-facing wrappers ---------------------------------------------------------------

def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be positive and finite, got {dt!r}")
    return dt


def step_buffer(k1: float, k2: float, k: float, dt: float) -> np.ndarray:
    """The packed FOH step ``[Φ (row-major), Γ0, Γ1]`` for the compiled loops."""
    buf = np.empty(8)
    foh_coefficients(float(k1), float(k2), float(k), _check_dt(dt), buf)
    return buf


def discretize_foh(k1: float, k2: float, k: float,
                   dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Γ0, Γ1) of the exact first-order-hold step over ``dt`` [s]."""
    buf = step_buffer(k1, k2, k, dt)
    return buf[:4].reshape(2, 2).copy(), buf[4:6].copy(), buf[6:8].copy()


def discretize_zoh(k1: float, k2: float, k: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of the exact zero-order-hold step over ``dt`` [s] (Γ = Γ0 of the FOH step)."""
    phi, g0, _ = discretize_foh(k1, k2, k, dt)
    return phi, g0


def zoh_transfer(k1: float, k2: float, k: float, dt: float) -> np.ndarray:
    """[a1, a0, b1, b0] of the ZOH discretisation of k/(s² + k2·s + k1) at ``dt`` [s].

    G(z) = (b1·z + b0)/(z² + a1·z + a0) = [1, 0]·(zI − Φ)⁻¹·Γ: the denominator is the
    characteristic polynomial of Φ and the numerator the first row of its adjugate.
    """
    phi, g = discretize_zoh(k1, k2, k, dt)
    a1 = -(phi[0, 0] + phi[1, 1])
    a0 = phi[0, 0] * phi[1, 1] - phi[0, 1] * phi[1, 0]
    b1 = g[0]
    b0 = phi[0, 1] * g[1] - phi[1, 1] * g[0]
    return np.array([a1, a0, b1, b0], dtype=float)


def simulate_foh(k1: float, k2: float, k: float, u: np.ndarray, dt: float,
                 x0: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """States x = [φ, φ̇] (n, 2) for the sampled input ``u`` taken as linear between samples."""
    u = np.ascontiguousarray(u, dtype=np.float64)
    return foh_simulate(step_buffer(k1, k2, k, dt), u, np.asarray(x0, dtype=np.float64))


def foh_prefilter(u: np.ndarray) -> np.ndarray:
    """The input with the (−1, 14, −1)/12 pre-filter applied (ends left as they are).

    A first-order hold reconstructs a smooth input with the gain sinc²(ω·h/2) ≈
    1 − (ω·h)²/12; the pre-filter's gain 1 + (ω·h)²/12 + O(h⁴) undoes it, so a fit at
    100 Hz simulates a 2 Hz roll as exactly as one at 1 kHz (used by the output-error
    fits: :mod:`rollid.estimators.oe`, :func:`rollid.fits.fit_output_error`).
    """
    u = np.asarray(u, dtype=np.float64)
    if u.size < 3:
        return u.copy()
    out = u.copy()
    out[1:-1] = u[1:-1] - (u[2:] - 2.0 * u[1:-1] + u[:-2]) / 12.0
    return out
