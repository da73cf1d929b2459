"""Per-sample loops of the differentiators (see :mod:`rollid.estimators.differentiators`).

The friendly classes validate everything and hand over finite float64 arrays and
a private copy of the state, which these loops update in place.

State layouts
-------------
Levant (both discretisations): ``[u_hat, r1, started]``.  ``started == 0``
means "take the first sample as u_hat and output zero".
Causal FIR: ``[started, x[k-m], ..., x[k-1]]`` (oldest first, ``m = len(c) - 1``).
"""

import numba as nb
import numpy as np


@nb.njit(cache=True)
def levant_implicit(u, state, h, a, b, out_r1):  # pragma: no cover - compiled
    """Backward-Euler step of the super-twisting differentiator, closed form.

    Gains ``a = alpha*sqrt(L)``, ``b = beta*L``; ``p`` is the error predicted from the
    old state, ``eps + (h*a*sqrt|eps| + h^2*b)*s = p`` with ``s`` in Sign(eps).
    """
    n = u.shape[0]
    du = np.empty(n)
    uh = state[0]
    r1 = state[1]
    started = state[2]
    ha = h * a
    hhb = h * h * b
    for k in range(n):
        uk = u[k]
        if started == 0.0:
            uh = uk
            started = 1.0
            du[k] = r1
            continue
        p = uk - uh - h * r1
        if abs(p) <= hhb:
            # Sliding: eps = 0 exactly and s = p/(h^2 b) in [-1, 1]; then
            # r1 + h*b*s equals (u_k - u_hat)/h, written so to avoid rounding drift.
            r1 = (uk - uh) / h
            uh = uk
            du[k] = r1
        else:
            q = abs(p) - hhb
            # Positive root of x^2 + h*a*x - q = 0 (x = sqrt|eps|), rationalised
            # so that small q does not cancel.
            x = 2.0 * q / (ha + np.sqrt(ha * ha + 4.0 * q))
            s = 1.0 if p > 0.0 else -1.0
            r1 = r1 + h * b * s
            uh = uk - s * x * x
            if out_r1:
                du[k] = r1
            else:
                du[k] = a * x * s + r1
    state[0] = uh
    state[1] = r1
    state[2] = started
    return du


@nb.njit(cache=True)
def levant_explicit(u, state, h, a, b, out_r1):  # pragma: no cover - compiled
    """Forward-Euler step of the super-twisting differentiator (chatters)."""
    n = u.shape[0]
    du = np.empty(n)
    uh = state[0]
    r1 = state[1]
    started = state[2]
    for k in range(n):
        uk = u[k]
        if started == 0.0:
            uh = uk
            started = 1.0
        e = uk - uh
        if e > 0.0:
            s = 1.0
        elif e < 0.0:
            s = -1.0
        else:
            s = 0.0
        rhat = a * np.sqrt(abs(e)) * s + r1
        if out_r1:
            du[k] = r1
        else:
            du[k] = rhat
        uh = uh + h * rhat
        r1 = r1 + h * b * s
    state[0] = uh
    state[1] = r1
    state[2] = started
    return du


@nb.njit(cache=True)
def causal_fir_derivative(u, state, c, scale):  # pragma: no cover - compiled
    """y[k] = scale * sum_{n>=1} c[n] * (x[k-n] - x[k]), valid because sum(c) == 0.

    Differencing against the newest sample makes a constant input give exactly
    zero and keeps a large offset from cancelling digits.
    """
    n = u.shape[0]
    m = c.shape[0] - 1
    du = np.empty(n)
    ext = np.empty(m + n)
    if n == 0:
        return du
    if state[0] == 0.0:
        for i in range(m):
            ext[i] = u[0]
        state[0] = 1.0
    else:
        for i in range(m):
            ext[i] = state[1 + i]
    for i in range(n):
        ext[m + i] = u[i]
    for k in range(n):
        j = m + k
        xk = ext[j]
        acc = 0.0
        for i in range(1, m + 1):
            acc += c[i] * (ext[j - i] - xk)
        du[k] = scale * acc
    for i in range(m):
        state[1 + i] = ext[n + i]
    return du
