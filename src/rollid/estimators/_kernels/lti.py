"""Second-order LTI recursion for simulating the roll model."""

import numba as nb
import numpy as np


@nb.njit(cache=True)
def foh_simulate(phi_d, g0, g1, u, x0):  # pragma: no cover - compiled
    """x[k+1] = Φ x[k] + Γ0 u[k] + Γ1 (u[k+1] - u[k]) for a 2-state system.

    Exact for an input that is linear between samples (first-order hold).
    Returns x with shape (n, 2); x[0] = x0.
    """
    n = u.shape[0]
    x = np.empty((n, 2))
    a = x0[0]
    b = x0[1]
    x[0, 0] = a
    x[0, 1] = b
    for i in range(n - 1):
        du = u[i + 1] - u[i]
        na = phi_d[0, 0] * a + phi_d[0, 1] * b + g0[0] * u[i] + g1[0] * du
        nb_ = phi_d[1, 0] * a + phi_d[1, 1] * b + g0[1] * u[i] + g1[1] * du
        a = na
        b = nb_
        x[i + 1, 0] = a
        x[i + 1, 1] = b
    return x
