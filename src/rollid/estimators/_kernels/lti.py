"""Second-order LTI recursion for simulating the roll model."""

import math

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


@nb.njit(cache=True)
def foh_coefficients(k1, k2, k, h, buf):  # pragma: no cover - compiled
    """Exact first-order-hold step of the roll model into ``buf[0:8]``, in closed form.

    For ẋ = A·x + B·u, A = [[0, 1], [−k1, −k2]], B = [0, k] and an input linear
    between samples: Φ = e^{Ah} (buf[0:4], row-major), Γ0 = A⁻¹(Φ − I)B (buf[4:6]),
    Γ1 = (A⁻²(Φ − I) − h·A⁻¹)B/h (buf[6:8]), so that
    x[k+1] = Φ·x[k] + Γ0·u[k] + Γ1·(u[k+1] − u[k]), as RollModel.simulate does.
    No matrix exponential call: cheap enough to redo whenever an estimate moves.
    Requires k1 ≠ 0.
    """
    sig = -0.5 * k2
    disc = sig * sig - k1
    if disc < 0.0:
        w = math.sqrt(-disc)
        e = math.exp(sig * h)
        c = e * math.cos(w * h)
        sn = e * math.sin(w * h) / w
        # Φ = c·I + sn·(A − σI)
        f00 = c - sn * sig
        f01 = sn
        f10 = -sn * k1
        f11 = c + sn * (-k2 - sig)
    else:
        r = math.sqrt(disc)
        s1 = sig + r
        s2 = sig - r
        if r > 1e-9 * (abs(sig) + 1.0):
            e1 = math.exp(s1 * h)
            e2 = math.exp(s2 * h)
            g1 = (e1 - e2) / (s1 - s2)            # coefficient of A
            g0 = (s1 * e2 - s2 * e1) / (s1 - s2)  # coefficient of I
        else:
            e1 = math.exp(sig * h)
            g1 = h * e1
            g0 = e1 * (1.0 - sig * h)
        f00 = g0
        f01 = g1
        f10 = -g1 * k1
        f11 = g0 - g1 * k2
    # A⁻¹ = [[-k2/k1, -1/k1], [1, 0]]; only the columns of Φ − I that meet B = [0, k] matter
    i00 = -k2 / k1
    i01 = -1.0 / k1
    q0 = f01 * k
    q1 = (f11 - 1.0) * k
    g0a = i00 * q0 + i01 * q1
    g0b = q0
    g1a = (i00 * g0a + i01 * g0b - i01 * k * h) / h
    g1b = g0a / h
    buf[0] = f00
    buf[1] = f01
    buf[2] = f10
    buf[3] = f11
    buf[4] = g0a
    buf[5] = g0b
    buf[6] = g1a
    buf[7] = g1b


#: Relative parameter change that makes varying_simulate rebuild its step.
REBUILD_REL = 1e-6


@nb.njit(cache=True)
def varying_simulate(u, k1h, k2h, kh, h, x0, prior):  # pragma: no cover - compiled
    """Roll angle and rate driven by u with parameters that change over time.

    Sample i → i+1 uses the last finite, stable (k1, k2, k) seen up to sample i
    (causal); before any, ``prior`` = (k1, k2, k).  Returns x (n, 2).

    The step is rebuilt only when a parameter has moved by more than ``REBUILD_REL``
    of its value since the last rebuild: a converged estimate creeps by far less
    per sample, and rebuilding (exp, cos, sin) at every sample of a 1 kHz record
    would cost more than the simulation itself.
    """
    n = u.shape[0]
    x = np.empty((n, 2))
    buf = np.empty(8)
    c1 = prior[0]
    c2 = prior[1]
    ck = prior[2]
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
        du = u[i + 1] - u[i]
        na = buf[0] * a + buf[1] * b + buf[4] * u[i] + buf[6] * du
        b = buf[2] * a + buf[3] * b + buf[5] * u[i] + buf[7] * du
        a = na
        x[i + 1, 0] = a
        x[i + 1, 1] = b
    return x
