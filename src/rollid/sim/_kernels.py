"""Compiled per-step loops of the vehicle simulator (numba).

No validation and no Python objects here: a flat float64 parameter vector ``p``
(indices below, filled by :func:`rollid.sim.vehicle.kernel_parameters`), float64
arrays in, float64 arrays out.  The friendly API lives in :mod:`rollid.sim.simulate`.

Frames (ISO 8855): x forward, y left, z up.  Positive roll φ = right side down,
which is what a left turn (a_y > 0) produces.  The "yaw frame" is the road-plane
frame that yaws with the car but does not roll.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# --- state vector -----------------------------------------------------------
S_VX, S_VY, S_R, S_PHI, S_PHID = 0, 1, 2, 3, 4
S_AFL, S_AFR, S_ARL, S_ARR = 5, 6, 7, 8  # lagged tyre slip angles (relaxation length)
S_INT = 9  # integral of the speed error (PI speed controller)
N_STATES = 10

# --- parameter vector ---------------------------------------------------------
(P_M, P_MS, P_MUF, P_MUR, P_A, P_B, P_L, P_HRA, P_HR, P_HCG, P_HUF, P_HUR, P_IA, P_IZ,
 P_TF, P_TR, P_HRCF, P_HRCR, P_RATIO, P_RSF, P_RSR,
 # per axle suspension: front block then rear block, each of length N_AX
 P_SUSP_F) = range(22)
N_AX = 9  # k_wheel, c3, bump gap, bump rate, c_bump, c_reb (wheel), knee (wheel), digression, arb
P_SUSP_R = P_SUSP_F + N_AX
P_TYRE_F = P_SUSP_R + N_AX
N_TY = 8  # Fz0, Ky_max (= pKy1·Fz0), pKy2, mu, pDy2, C, E, relaxation length
P_TYRE_R = P_TYRE_F + N_TY
P_CDA = P_TYRE_R + N_TY
P_FRR = P_CDA + 1
P_BANK = P_FRR + 1
P_KP = P_BANK + 1  # speed controller gains [1/s], [1/s²]
P_KI = P_KP + 1
P_XS = P_KI + 1  # sensor position: forward of CoG, left, height above roll axis
P_YS = P_XS + 1
P_ZS = P_YS + 1
P_ES = P_ZS + 1  # sprung CoG ahead of the whole car's CoG [m]
N_PARAMS = P_ES + 1

G0 = 9.80665
#: Fixed-point passes resolving the load-transfer loop (see ``deriv``).
N_ITER = 3
RHO_AIR = 1.2

# --- auxiliary outputs -------------------------------------------------------
(A_AY, A_PHIDD, A_RDOT, A_AYM, A_AYROAD, A_DELTA, A_AX,
 A_FZFL, A_FZFR, A_FZRL, A_FZRR, A_FYF, A_FYR, A_MSUSP) = range(14)
N_AUX = 14


@nb.njit(cache=True)
def _spring(z, k, c3, gap, kbs):  # pragma: no cover - compiled
    """Wheel-referred spring + bump-stop force [N] for compression z [m] from ride height."""
    f = k * (z + c3 * z * z * z)
    if z > gap:
        f += kbs * (z - gap)
    return f


@nb.njit(cache=True)
def _damper(v, cb, cr, knee, dig):  # pragma: no cover - compiled
    """Wheel-referred damper force [N] at compression velocity v [m/s]: bilinear, digressive
    above the knee (slope ratio ``dig``), different in bump (v > 0) and rebound."""
    c = cb if v >= 0.0 else cr
    av = abs(v)
    if av <= knee:
        f = c * av
    else:
        f = c * (knee + dig * (av - knee))
    return f if v >= 0.0 else -f


@nb.njit(cache=True)
def axle_roll_moment(phi, phid, p, base, track):  # pragma: no cover - compiled
    """Roll moment [N·m] the suspension of one axle exerts against roll (positive for φ > 0)."""
    s = math.sin(phi)
    c = math.cos(phi)
    half = 0.5 * track
    z = half * s  # compression of the right wheel, the left one extends by as much
    zd = half * c * phid
    k = p[base]
    c3 = p[base + 1]
    gap = p[base + 2]
    kbs = p[base + 3]
    cb = p[base + 4]
    cr = p[base + 5]
    knee = p[base + 6]
    dig = p[base + 7]
    arb = p[base + 8]
    m_spring = half * (_spring(z, k, c3, gap, kbs) - _spring(-z, k, c3, gap, kbs))
    m_damp = half * (_damper(zd, cb, cr, knee, dig) - _damper(-zd, cb, cr, knee, dig))
    return m_spring + m_damp + arb * phi


@nb.njit(cache=True)
def tyre_fy(alpha, fz, p, base):  # pragma: no cover - compiled
    """Pacejka Magic Formula lateral force [N] at slip angle alpha [rad] and load fz [N].

    F_y = D·sin(C·atan(B·α − E·(B·α − atan(B·α)))), D = μ(F_z)·F_z,
    μ(F_z) = μ0·(1 + p_Dy2·dfz), K_y(F_z) = K_max·sin(2·atan(F_z/(p_Ky2·F_z0))), B = K_y/(C·D)
    (Pacejka, Tire and Vehicle Dynamics, 3rd ed. 2012, §4.3, without camber and offsets).
    """
    if fz <= 0.0:
        return 0.0  # wheel lifted
    fz0 = p[base]
    dfz = (fz - fz0) / fz0
    mu = p[base + 3] * (1.0 + p[base + 4] * dfz)
    if mu < 0.05:
        mu = 0.05
    cc = p[base + 5]
    ee = p[base + 6]
    d = mu * fz
    u = fz / (p[base + 2] * fz0)
    ky = p[base + 1] * 2.0 * u / (1.0 + u * u)  # = K_max·sin(2·atan(u)), cheaper
    b = ky / (cc * d)
    ba = b * alpha
    return d * math.sin(cc * math.atan(ba - ee * (ba - math.atan(ba))))


@nb.njit(cache=True)
def deriv(x, sw, vref, bank, bankdd, p, dx, aux):  # pragma: no cover - compiled
    """State derivative dx of the vehicle at state x, steering-wheel angle sw [rad], target
    speed vref [m/s], road bank β [rad] and its second time derivative β̈ [rad/s²] (a bank
    that changes along the road turns the road frame, in which φ is measured); fills aux
    (see A_* indices) with the algebraic outputs."""
    vx = x[S_VX]
    vy = x[S_VY]
    r = x[S_R]
    phi = x[S_PHI]
    phid = x[S_PHID]
    m = p[P_M]
    ms = p[P_MS]
    a = p[P_A]
    b = p[P_B]
    wb = p[P_L]
    hr = p[P_HR]
    tf = p[P_TF]
    tr = p[P_TR]
    gs = G0 * math.sin(bank)
    gc = G0 * math.cos(bank)
    sphi = math.sin(phi)
    cphi = math.cos(phi)

    # Steering and roll steer; the kinematic slip angles of the four wheels.
    delta_f = sw / p[P_RATIO] + p[P_RSF] * phi
    delta_r = p[P_RSR] * phi
    vxs = vx if vx > 1.0 else 1.0  # keeps slip angles defined near standstill
    afl_k = delta_f - math.atan2(vy + a * r, vxs - 0.5 * tf * r)
    afr_k = delta_f - math.atan2(vy + a * r, vxs + 0.5 * tf * r)
    arl_k = delta_r - math.atan2(vy - b * r, vxs - 0.5 * tr * r)
    arr_k = delta_r - math.atan2(vy - b * r, vxs + 0.5 * tr * r)

    # Longitudinal: PI speed controller with feed-forward of the running resistances.
    f_aero = 0.5 * RHO_AIR * p[P_CDA] * vx * abs(vx)
    f_rr = p[P_FRR] * m * gc
    err = vref - vx
    fx = f_aero + f_rr + m * (p[P_KP] * err + p[P_KI] * x[S_INT])
    fmax = 0.8 * m * G0
    if fx > fmax:
        fx = fmax
    elif fx < -fmax:
        fx = -fmax

    # Suspension roll moments per axle (depend on states only).
    mf = axle_roll_moment(phi, phid, p, P_SUSP_F, tf)
    mr = axle_roll_moment(phi, phid, p, P_SUSP_R, tr)
    msusp = mf + mr

    # Mass matrix of lateral + roll motion (yaw frame, roll axis at height h_ra):
    #   m·a_y − m_s·h_r·cosφ·φ̈ = ΣF_y − m·g·sinβ − m_s·h_r·φ̇²·sinφ
    #   −m_s·h_r·cosφ·(a_y + e·ṙ) + I_A·φ̈ = m_s·g·h_r·sin(φ+β) − M_susp
    # (ṙ from the yaw balance; the yaw equation neglects roll-yaw inertia coupling).
    m12 = -ms * hr * cphi
    ia = p[P_IA]
    det = m * ia - m12 * m12
    # φ is relative to the road; the body's inertial roll acceleration is φ̈ + β̈
    rhs2 = ms * G0 * hr * math.sin(phi + bank) - msusp - p[P_IA] * bankdd

    # Wheel loads depend on the lateral forces (roll-centre load transfer) and the forces on
    # the loads: a short fixed-point iteration resolves the algebraic loop (contraction ~0.05).
    fz0f = m * gc * b / wb
    fz0r = m * gc * a / wb
    fyf_v = 0.0
    fyr = 0.0
    ay = vx * r
    ax = (fx - f_aero - f_rr) / m
    fzfl = fzfr = fzrl = fzrr = 0.0
    fxf = 0.0
    mz_fx = 0.0
    rdot = 0.0
    rhs2e = rhs2
    for _ in range(N_ITER):
        ayg = ay + gs  # lateral inertial + gravity load per unit mass
        dzf = ((fyf_v - p[P_MUF] * ayg) * p[P_HRCF] + p[P_MUF] * ayg * p[P_HUF] + mf) / tf
        dzr = ((fyr - p[P_MUR] * ayg) * p[P_HRCR] + p[P_MUR] * ayg * p[P_HUR] + mr) / tr
        dzx = m * ax * p[P_HCG] / wb
        fzfl = 0.5 * fz0f - dzf - 0.5 * dzx
        fzfr = 0.5 * fz0f + dzf - 0.5 * dzx
        fzrl = 0.5 * fz0r - dzr + 0.5 * dzx
        fzrr = 0.5 * fz0r + dzr + 0.5 * dzx
        fyfl = tyre_fy(x[S_AFL], fzfl, p, P_TYRE_F)
        fyfr = tyre_fy(x[S_AFR], fzfr, p, P_TYRE_F)
        fyrl = tyre_fy(x[S_ARL], fzrl, p, P_TYRE_R)
        fyrr = tyre_fy(x[S_ARR], fzrr, p, P_TYRE_R)
        cd = math.cos(delta_f)
        sd = math.sin(delta_f)
        fyf_v = (fyfl + fyfr) * cd
        fxf = -(fyfl + fyfr) * sd
        # The steered front forces' longitudinal components act at ±t_f/2: a yaw moment.
        mz_fx = 0.5 * tf * (fyfl - fyfr) * sd
        fyr = (fyrl + fyrr) * math.cos(delta_r)
        rdot = (a * fyf_v - b * fyr + mz_fx) / p[P_IZ]
        rhs1 = fyf_v + fyr - m * gs - ms * hr * phid * phid * sphi
        # The sprung CoG sits e = a - a_s ahead of the whole car's CoG, so the roll axis
        # below it accelerates laterally by a_y + e·ṙ.
        rhs2e = rhs2 - m12 * p[P_ES] * rdot
        ay = (ia * rhs1 - m12 * rhs2e) / det
        ax = (fx + fxf - f_aero - f_rr) / m
    phidd = (m * rhs2e - m12 * rhs1) / det

    dx[S_VX] = ax + vy * r
    dx[S_VY] = ay - vx * r
    dx[S_R] = rdot
    dx[S_PHI] = phid
    dx[S_PHID] = phidd
    # First-order tyre lag: (σ/v)·dα/dt + α = α_kin.
    rf = vxs / p[P_TYRE_F + 7]
    rr = vxs / p[P_TYRE_R + 7]
    dx[S_AFL] = rf * (afl_k - x[S_AFL])
    dx[S_AFR] = rf * (afr_k - x[S_AFR])
    dx[S_ARL] = rr * (arl_k - x[S_ARL])
    dx[S_ARR] = rr * (arr_k - x[S_ARR])
    dx[S_INT] = err

    # Chassis-fixed accelerometer at (x_s, y_s, z_s) from the roll axis below the CoG, rolling
    # with the body: specific force along the body y axis.
    xs = p[P_XS]
    ys = p[P_YS]
    zs = p[P_ZS]
    ay_pt = ay + xs * rdot
    aux[A_AY] = ay
    aux[A_PHIDD] = phidd
    aux[A_RDOT] = rdot
    aux[A_AYM] = ay_pt * cphi + G0 * math.sin(phi + bank) - zs * phidd - ys * phid * phid
    # Kinematic lateral acceleration of the sensor point in the road plane (no gravity).
    aux[A_AYROAD] = (ay_pt - ys * (phidd * sphi + phid * phid * cphi)
                     - zs * (phidd * cphi - phid * phid * sphi))
    aux[A_DELTA] = delta_f
    aux[A_AX] = ax
    aux[A_FZFL] = fzfl
    aux[A_FZFR] = fzfr
    aux[A_FZRL] = fzrl
    aux[A_FZRR] = fzrr
    aux[A_FYF] = fyf_v
    aux[A_FYR] = fyr
    aux[A_MSUSP] = msusp


@nb.njit(cache=True)
def integrate(x0, sw_half, vref_half, bank_half, bankdd_half, p, h):  # pragma: no cover
    """Fixed-step classical RK4.

    sw_half, vref_half, bank_half, bankdd_half: steering-wheel angle, target speed, road bank
    and its second derivative on a grid of h/2 (length 2n+1, so RK4's midpoints need no
    interpolation).  Returns (states (n+1, N_STATES),
    aux (n+1, N_AUX)) at the steps 0..n.
    """
    n = (sw_half.shape[0] - 1) // 2
    xs = np.empty((n + 1, N_STATES))
    auxs = np.empty((n + 1, N_AUX))
    x = x0.copy()
    k1 = np.empty(N_STATES)
    k2 = np.empty(N_STATES)
    k3 = np.empty(N_STATES)
    k4 = np.empty(N_STATES)
    xt = np.empty(N_STATES)
    aux = np.empty(N_AUX)
    scratch = np.empty(N_AUX)
    for i in range(n):
        j = 2 * i
        deriv(x, sw_half[j], vref_half[j], bank_half[j], bankdd_half[j], p, k1, aux)
        xs[i] = x
        auxs[i] = aux
        for q in range(N_STATES):
            xt[q] = x[q] + 0.5 * h * k1[q]
        deriv(xt, sw_half[j + 1], vref_half[j + 1], bank_half[j + 1], bankdd_half[j + 1], p,
              k2, scratch)
        for q in range(N_STATES):
            xt[q] = x[q] + 0.5 * h * k2[q]
        deriv(xt, sw_half[j + 1], vref_half[j + 1], bank_half[j + 1], bankdd_half[j + 1], p,
              k3, scratch)
        for q in range(N_STATES):
            xt[q] = x[q] + h * k3[q]
        deriv(xt, sw_half[j + 2], vref_half[j + 2], bank_half[j + 2], bankdd_half[j + 2], p,
              k4, scratch)
        for q in range(N_STATES):
            x[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
    deriv(x, sw_half[2 * n], vref_half[2 * n], bank_half[2 * n], bankdd_half[2 * n], p, k1,
          aux)
    xs[n] = x
    auxs[n] = aux
    return xs, auxs
