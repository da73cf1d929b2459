"""Output-error simulation of the roll model with its parameter sensitivities.

The exact first-order-hold recursion (see :mod:`rollid.lti`)::

    x[i+1] = Φ·x[i] + Γ0·u[i] + Γ1·(u[i+1] − u[i]),      x = [φ, φ̇]

differentiated with respect to θ = (k1, k2, k), with (∂Φ, ∂Γ0, ∂Γ1)/∂θ_j given::

    s_j[i+1] = Φ·s_j[i] + ∂Φ_j·x[i] + ∂Γ0_j·u[i] + ∂Γ1_j·(u[i+1] − u[i])

and the free responses Φ^i·e_0, Φ^i·e_1 (the sensitivities to the initial state).
This is the exact Jacobian of the discrete model, not a finite-difference one.
"""

import numba as nb
import numpy as np

#: Below this the free response is set to zero: its products would be denormal numbers.
TINY = 1e-150


@nb.njit(cache=True)
def oe_simulate(c, dc, u, x0, s0, want_sens):  # pragma: no cover - compiled
    """State and sensitivities of the FOH recursion.

    c : (8,) Φ (row-major), Γ0, Γ1; dc : (3, 8) their derivatives by k1, k2, k;
    u : (n,) input; x0 : (2,) initial state; s0 : (3, 2) initial sensitivities
    (non-zero when the initial state is a function of θ).
    Returns x (n, 2); dy (n, 3) = ∂φ̇/∂(k1, k2, k); fr (n, 2) = φ̇ of the free
    responses to x0 = e_0 and e_1.  With ``want_sens`` false only x is filled.
    """
    n = u.shape[0]
    x = np.empty((n, 2))
    dy = np.zeros((n, 3))
    fr = np.zeros((n, 2))
    a = x0[0]
    b = x0[1]
    s = np.empty((3, 2))
    for j in range(3):
        s[j, 0] = s0[j, 0]
        s[j, 1] = s0[j, 1]
    # free responses: columns of Φ^i
    f00 = 1.0
    f10 = 0.0
    f01 = 0.0
    f11 = 1.0
    x[0, 0] = a
    x[0, 1] = b
    if want_sens:
        for j in range(3):
            dy[0, j] = s[j, 1]
        fr[0, 0] = f10
        fr[0, 1] = f11
    for i in range(n - 1):
        ui = u[i]
        du = u[i + 1] - ui
        if want_sens:
            for j in range(3):
                d = dc[j]
                p = s[j, 0]
                q = s[j, 1]
                s[j, 0] = (c[0] * p + c[1] * q + d[0] * a + d[1] * b + d[4] * ui
                           + d[6] * du)
                s[j, 1] = (c[2] * p + c[3] * q + d[2] * a + d[3] * b + d[5] * ui
                           + d[7] * du)
                dy[i + 1, j] = s[j, 1]
            g00 = c[0] * f00 + c[1] * f10
            g10 = c[2] * f00 + c[3] * f10
            g01 = c[0] * f01 + c[1] * f11
            g11 = c[2] * f01 + c[3] * f11
            f00 = g00
            f10 = g10
            f01 = g01
            f11 = g11
            if abs(f00) + abs(f10) + abs(f01) + abs(f11) < TINY:
                # a decayed free response: exact zeros, not denormals (100× slower to use)
                f00 = f10 = f01 = f11 = 0.0
            fr[i + 1, 0] = f10
            fr[i + 1, 1] = f11
        na = c[0] * a + c[1] * b + c[4] * ui + c[6] * du
        b = c[2] * a + c[3] * b + c[5] * ui + c[7] * du
        a = na
        x[i + 1, 0] = a
        x[i + 1, 1] = b
    return x, dy, fr


@nb.njit(cache=True)
def _expm_small(m):  # pragma: no cover - compiled
    """e^m for a small dense matrix: scaling and squaring with a 16-term Taylor series.

    After scaling ‖m‖₁ ≤ 1/4, the truncation error is below 0.25¹⁷/17! ≈ 10⁻²⁵.
    """
    n = m.shape[0]
    nrm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(m[i, j])
        nrm = max(nrm, col)
    s = 0
    while nrm > 0.25:
        nrm *= 0.5
        s += 1
    x = m / (2.0 ** s)
    # Horner: I + x(I + x/2(I + x/3(...)))
    e = np.eye(n)
    for k in range(16, 0, -1):
        e = np.eye(n) + (x @ e) / k
    for _ in range(s):
        e = e @ e
    return e


@nb.njit(cache=True)
def foh_derivatives(k1, k2, k, h):  # pragma: no cover - compiled
    """The FOH step c = [Φ (row-major), Γ0, Γ1] (8,) and ∂c/∂(k1, k2, k) (3, 8).

    e^M of M = [[A·h, B·h, 0], [0, 0, 1], [0, 0, 0]] holds Φ, Γ0 and Γ1 (see rollid.lti);
    its derivative in the direction E_j = ∂M/∂θ_j is the upper-right block of the
    exponential of [[M, E_j], [0, M]] (Van Loan 1978).  All three directions at once:
    one 16×16 block-triangular exponential.
    """
    big = np.zeros((16, 16))
    for b in range(4):
        o = 4 * b
        big[o + 0, o + 1] = h
        big[o + 1, o + 0] = -k1 * h
        big[o + 1, o + 1] = -k2 * h
        big[o + 1, o + 2] = k * h
        big[o + 2, o + 3] = 1.0
    big[1, 4 + 0] = -h      # ∂M/∂k1
    big[1, 8 + 1] = -h      # ∂M/∂k2
    big[1, 12 + 2] = h      # ∂M/∂k
    e = _expm_small(big)
    c = np.empty(8)
    dc = np.empty((3, 8))
    c[0] = e[0, 0]
    c[1] = e[0, 1]
    c[2] = e[1, 0]
    c[3] = e[1, 1]
    c[4] = e[0, 2]
    c[5] = e[1, 2]
    c[6] = e[0, 3]
    c[7] = e[1, 3]
    for j in range(3):
        o = 4 * (j + 1)
        dc[j, 0] = e[0, o + 0]
        dc[j, 1] = e[0, o + 1]
        dc[j, 2] = e[1, o + 0]
        dc[j, 3] = e[1, o + 1]
        dc[j, 4] = e[0, o + 2]
        dc[j, 5] = e[1, o + 2]
        dc[j, 6] = e[0, o + 3]
        dc[j, 7] = e[1, o + 3]
    return c, dc


@nb.njit(cache=True)
def free_forced(c, u, x0):  # pragma: no cover - compiled
    """φ̇ of the forced response to u from x0, and of the free responses to e_0, e_1.

    Returns (n, 3): columns forced, free e_0, free e_1 (for the linear sub-problem).
    """
    n = u.shape[0]
    out = np.empty((n, 3))
    a = x0[0]
    b = x0[1]
    f00 = 1.0
    f10 = 0.0
    f01 = 0.0
    f11 = 1.0
    out[0, 0] = b
    out[0, 1] = 0.0
    out[0, 2] = 1.0
    for i in range(n - 1):
        ui = u[i]
        du = u[i + 1] - ui
        na = c[0] * a + c[1] * b + c[4] * ui + c[6] * du
        b = c[2] * a + c[3] * b + c[5] * ui + c[7] * du
        a = na
        g00 = c[0] * f00 + c[1] * f10
        g10 = c[2] * f00 + c[3] * f10
        g01 = c[0] * f01 + c[1] * f11
        g11 = c[2] * f01 + c[3] * f11
        f00 = g00
        f10 = g10
        f01 = g01
        f11 = g11
        if abs(f00) + abs(f10) + abs(f01) + abs(f11) < TINY:
            f00 = f10 = f01 = f11 = 0.0
        out[i + 1, 0] = b
        out[i + 1, 1] = f10
        out[i + 1, 2] = f11
    return out
