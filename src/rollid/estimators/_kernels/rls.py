"""Compiled loops of Method 1 (recursive least squares on the discrete roll model).

Layouts of the ``cfg`` and ``state`` vectors are defined here as module
constants (numba folds them into the compiled code) and mirrored by
:mod:`rollid.estimators.rls`, which is the only caller.
"""

import math

import numba as nb
import numpy as np

from ...lti import foh_coefficients, foh_step

# -- cfg layout ---------------------------------------------------------------
C_FB0, C_FB1, C_FB2, C_FA1, C_FA2 = 0, 1, 2, 3, 4  # biquad pre-filter (DF2T); identity = 1,0,0,0,0
C_DECIM = 5          # regression every DECIM input samples
C_T = 6              # regression sample interval [s]
C_MODE = 7           # forgetting: 0 constant, 1 bounded-gain, 2 variable (Fortescue, clamped)
C_LAM = 8            # λ (constant) or λ0 (lower clamp)
C_K0 = 9             # bounded-gain trace bound
C_SIGMA0 = 10        # variable forgetting: expected residual power × memory
C_GATE = 11          # 1: excitation gate on
C_GATE_Y = 12        # gate threshold on RMS of filtered roll rate [rad/s]
C_GATE_V = 13        # gate threshold on RMS of v = d a_y/dt [m/s³]
C_GATE_A = 14        # gate smoothing factor per regression sample
C_YS = 15            # scale of y in the regression [rad/s]
C_VS = 16            # scale of v in the regression [m/s³]
C_DT = 17            # input sample interval [s]
C_VEXT = 18          # 1: v supplied by the caller (paper mode), 0: forward difference of u
C_PK1, C_PK2, C_PK = 19, 20, 21  # prior model for the online roll angle before the first estimate
C_NB = 22            # taps on v: 2 (the paper's model) or 3 (one more, see rls.py)
C_JOSEPH = 23        # 1: covariance by the Joseph form, 0: the standard update (symmetrised)
C_NOPHI = 24         # 1: no online roll angle (nan in the outputs and the state)
N_CFG = 25

# -- state layout -------------------------------------------------------------
S_FU = 0             # 2 values: pre-filter state of u
S_FY = 2             # 2 values: pre-filter state of y
S_CNT = 4            # input samples since the last regression sample
S_NREG = 5           # regression samples taken (capped at 3)
S_U1, S_U2, S_U3, S_Y1, S_Y2, S_V1, S_V2, S_V3 = 6, 7, 8, 9, 10, 11, 12, 13
S_MSY, S_MSV = 14, 15
S_TH = 16            # NPMAX values: θ = [a1, a0, b1', b0', b−1'] (b scaled)
NPMAX = 5
S_P = 21             # NPMAX² values: P, row-major with stride NPMAX
S_NUPD = 46          # accepted updates
S_K1, S_K2, S_KK, S_HASV = 47, 48, 49, 50   # last valid continuous model
S_PHI, S_PHID, S_UPREV, S_INIT = 51, 52, 53, 54
S_M = 55             # 4 values: Φ of the online roll-angle model (first-order hold)
S_N = 59             # 4 values: its Γ0 and Γ1
S_LAMBDA = 63        # last forgetting factor used
S_MK1, S_MK2, S_MK = 64, 65, 66  # model currently loaded into S_M/S_N
S_TAG = 67           # layout tag: STATE_TAG, so a state of another layout is refused
N_STATE = 68
#: changes whenever the state layout does (the number is the layout's version)
STATE_TAG = 2.0

# -- output columns -----------------------------------------------------------
O_K1, O_K2, O_K, O_STATUS, O_GATE, O_PHI, O_PHID, O_LAMBDA = 0, 1, 2, 3, 4, 5, 6, 7
N_OUT = 8

# conversion status codes
ST_OK, ST_NODATA, ST_A0, ST_NEGREAL, ST_UNSTABLE = 0, 1, 2, 3, 4


@nb.njit(cache=True)
def theta_to_continuous(a1, a0, b1, b0, T):  # pragma: no cover - compiled
    """(k1, k2, k, status) of the discrete model z² + a1·z + a0, (b1·z + b0) at interval T.

    Exact pole mapping s = ln(z)/T and DC-gain matching (final value theorem).
    """
    nan = np.nan
    if not (a0 > 0.0):
        return nan, nan, nan, ST_A0
    disc = a1 * a1 - 4.0 * a0
    if disc < 0.0:
        r2 = a0                      # |z|² of the complex pair
        if r2 >= 1.0:
            return nan, nan, nan, ST_UNSTABLE
        ang = math.atan2(math.sqrt(-disc), -a1)
        lr = 0.5 * math.log(r2)      # ln|z|
        k2 = -2.0 * lr / T
        k1 = (lr * lr + ang * ang) / (T * T)
    else:
        sq = math.sqrt(disc)
        z1 = 0.5 * (-a1 + sq)
        z2 = 0.5 * (-a1 - sq)
        if z2 <= 0.0:
            return nan, nan, nan, ST_NEGREAL
        if z1 >= 1.0:
            return nan, nan, nan, ST_UNSTABLE
        s1 = math.log(z1) / T
        s2 = math.log(z2) / T
        k1 = s1 * s2
        k2 = -(s1 + s2)
    # 1 + a1 + a0 = (1 − z1)(1 − z2) = |1 − z|² is > 0 here: both poles are inside the
    # unit circle, so the DC gain is always defined (no status for it)
    k0 = (b1 + b0) / (1.0 + a1 + a0)
    return k1, k2, k0 * k1, ST_OK


@nb.njit(cache=True)
def _dc_gain_model(th, ys, vs, npar, T):  # pragma: no cover - compiled
    bsum = 0.0
    for j in range(2, npar):
        bsum += th[j]
    # the b-taps only enter through their sum (the DC gain), so fold them into one b1
    return theta_to_continuous(th[0], th[1], bsum * ys / vs, 0.0, T)


@nb.njit(inline="always")
def _biquad(b0, b1, b2, a1, a2, s0, s1, x):  # pragma: no cover - compiled
    """One direct-form-II-transposed biquad step (a0 = 1): (y, new s0, new s1)."""
    y = b0 * x + s0
    return y, b1 * x - a1 * y + s1, b2 * x - a2 * y


@nb.njit(inline="always")
def _innovation(P, psi, th, pp, npar, target):  # pragma: no cover - compiled
    """e = y − ψᵀθ and s = ψᵀPψ of eq. 18, with P·ψ left in ``pp``."""
    s = 0.0
    e = target
    for r in range(npar):
        acc = 0.0
        for c in range(npar):
            acc += P[r, c] * psi[c]
        pp[r] = acc
        s += psi[r] * acc
        e -= psi[r] * th[r]
    return e, s


@nb.njit(inline="always")
def _forgetting(mode, lam0, k0, sigma0, P, npar, e, s):  # pragma: no cover - compiled
    """The forgetting factor λ of this update: constant, bounded-gain or variable."""
    if mode == 0:
        return lam0
    if mode == 1:
        # Bounded-gain forgetting in discrete form: forget only while the trace of P is
        # below k0, so P can never grow past it.
        trp = 0.0
        for r in range(npar):
            trp += P[r, r]
        lam = 1.0 - (1.0 - lam0) * (1.0 - trp / k0)
        return min(max(lam, lam0), 1.0)
    # Fortescue et al. (1981): keep the a-posteriori information constant; clamped so
    # that a large residual cannot wipe the memory at once.
    lam = 1.0 - e * e / (sigma0 * (1.0 + s))
    return min(max(lam, lam0), 1.0)


@nb.njit(inline="always")
def _standard_update(P, pp, npar, inv_den, inv_lam):  # pragma: no cover - compiled
    """P ← (P − P·ψ·ψᵀ·P/(λ + ψᵀPψ))/λ (eq. 18), written symmetric.

    Only the upper triangle is computed and mirrored, so round-off cannot make P drift
    away from symmetry; it can still lose positive definiteness when P is badly
    conditioned, which the Joseph form keeps.
    """
    for r in range(npar):
        for c in range(r, npar):
            m = (P[r, c] - pp[r] * pp[c] * inv_den) * inv_lam
            P[r, c] = m
            P[c, r] = m


@nb.njit(inline="always")
def _joseph_update(P, pp, psi, npar, lam, inv_den, inv_lam):  # pragma: no cover - compiled
    """P ← ((I − g·ψᵀ)·P·(I − g·ψᵀ)ᵀ + λ·g·gᵀ)/λ with g = Pψ/(λ + ψᵀPψ).

    Algebraically the standard update; as a sum of a congruence of P and a positive
    semi-definite term it stays positive (semi-)definite under round-off.
    """
    a = np.empty((NPMAX, NPMAX))
    ap = np.empty((NPMAX, NPMAX))
    g = np.empty(NPMAX)
    for r in range(npar):
        g[r] = pp[r] * inv_den
    for r in range(npar):
        for c in range(npar):
            a[r, c] = (1.0 if r == c else 0.0) - g[r] * psi[c]
    for r in range(npar):
        for c in range(npar):
            acc = 0.0
            for q in range(npar):
                acc += a[r, q] * P[q, c]
            ap[r, c] = acc
    for r in range(npar):
        for c in range(r, npar):
            acc = 0.0
            for q in range(npar):
                acc += ap[r, q] * a[c, q]
            m = (acc + lam * g[r] * g[c]) * inv_lam
            P[r, c] = m
            P[c, r] = m


@nb.njit(cache=True)
def rls_identifier(u, y, vext, cfg, st, out):  # pragma: no cover - compiled
    """Run the whole Method-1 chain sample by sample; ``st`` is updated in place.

    Per input sample: pre-filter u and y alike, decimate, form the regression
    ψ = [−y_{k−1}, −y_{k−2}, v_{k−1}, v_{k−2}(, v_{k−3})], gate, update θ and P
    with the chosen forgetting, convert to (k1, k2, k), and advance the online
    roll angle with the last valid model.

    ``out`` is a tuple of ``N_OUT`` arrays of length n, one per output column ``O_*``
    (separate arrays, not one (n, N_OUT) block: the caller hands them out without
    copying strided columns, and a chunk's outputs are 8 small allocations that the
    heap reuses instead of one 4 MB block mapped afresh for every chunk).

    The state is unpacked into locals for the loop and packed back at the end:
    held in an array that may alias the outputs, every value would be reloaded
    from memory at each step (several times slower).
    """
    n = u.shape[0]
    decim = cfg[C_DECIM]
    T = cfg[C_T]
    h = cfg[C_DT]
    mode = int(cfg[C_MODE])
    lam0 = cfg[C_LAM]
    k0 = cfg[C_K0]
    sigma0 = cfg[C_SIGMA0]
    ys = cfg[C_YS]
    vs = cfg[C_VS]
    inv_ys = 1.0 / ys
    inv_vs = 1.0 / vs
    nb_ = cfg[C_NB]
    npar = 2 + int(nb_)
    vmode = cfg[C_VEXT] == 1.0
    gate_on = cfg[C_GATE] == 1.0
    gy2 = cfg[C_GATE_Y] ** 2
    gv2 = cfg[C_GATE_V] ** 2
    ga = cfg[C_GATE_A]
    joseph = cfg[C_JOSEPH] == 1.0
    fb0, fb1, fb2, fa1, fa2 = cfg[C_FB0], cfg[C_FB1], cfg[C_FB2], cfg[C_FA1], cfg[C_FA2]
    track = cfg[C_NOPHI] != 1.0
    # --- unpack ---
    fu0, fu1, fy0, fy1 = st[S_FU], st[S_FU + 1], st[S_FY], st[S_FY + 1]
    cnt, nreg = st[S_CNT], st[S_NREG]
    u1, u2, u3 = st[S_U1], st[S_U2], st[S_U3]
    y1, y2 = st[S_Y1], st[S_Y2]
    v1s, v2s, v3s = st[S_V1], st[S_V2], st[S_V3]
    msy, msv = st[S_MSY], st[S_MSV]
    th = np.empty(NPMAX)
    P = np.empty((NPMAX, NPMAX))
    for r in range(NPMAX):
        th[r] = st[S_TH + r]
        for c in range(NPMAX):
            P[r, c] = st[S_P + NPMAX * r + c]
    nupd = st[S_NUPD]
    vk1, vk2, vkk, hasv = st[S_K1], st[S_K2], st[S_KK], st[S_HASV]
    phi, phid, uprev, init = st[S_PHI], st[S_PHID], st[S_UPREV], st[S_INIT]
    lam = st[S_LAMBDA]
    fo = np.empty(8)
    for j in range(8):
        fo[j] = st[S_M + j]
    mk1, mk2, mkk = st[S_MK1], st[S_MK2], st[S_MK]
    psi = np.empty(NPMAX)
    pp = np.empty(NPMAX)
    nan = np.nan
    if nupd > 0.0:
        ok1, ok2, okk, ostat = _dc_gain_model(th, ys, vs, npar, T)
    else:
        ok1, ok2, okk, ostat = nan, nan, nan, ST_NODATA
    if not track:
        # the final model only (~40 % of the work at 1 kHz is the roll angle's FOH step
        # and its coefficients at every new model): a state without a roll angle has nan
        # there, so a run continued from it cannot give a silently wrong one
        phi, phid = nan, nan
    # outputs of one sample (RecursiveLeastSquares.final_only): each sample overwrites
    # the last, instead of eight output streams
    full = out[0].shape[0] == n
    for i in range(n):
        ui = u[i]
        yi = y[i]
        # --- online roll angle (raw a_y, last valid model or the prior) ---
        if init == 0.0:
            init = 1.0
            if track:
                mk1, mk2, mkk = cfg[C_PK1], cfg[C_PK2], cfg[C_PK]
                foh_coefficients(mk1, mk2, mkk, h, fo)
                phi = mkk / mk1 * ui
                phid = 0.0
                uprev = ui
            # start the pre-filters at rest on the first sample so no step enters the fit
            fu0 = ui * (1.0 - fb0)
            fu1 = ui * (fb2 - fa2)
            fy0 = yi * (1.0 - fb0)
            fy1 = yi * (fb2 - fa2)
        elif track:
            if hasv == 1.0 and (vk1 != mk1 or vk2 != mk2 or vkk != mkk):
                mk1, mk2, mkk = vk1, vk2, vkk
                foh_coefficients(mk1, mk2, mkk, h, fo)
            phi, phid = foh_step(fo, phi, phid, uprev, ui - uprev)
            uprev = ui
        # --- identical pre-filter on both sides of the regression (DF2T biquads) ---
        uf, fu0, fu1 = _biquad(fb0, fb1, fb2, fa1, fa2, fu0, fu1, ui)
        yf, fy0, fy1 = _biquad(fb0, fb1, fb2, fa1, fa2, fy0, fy1, yi)
        gate_open = 0.0
        cnt += 1.0
        if cnt >= decim or nreg == 0.0:
            cnt = 0.0
            if vmode:
                # paper: v_{k-j} is the differentiator's output j steps back
                v1 = v1s
                v2 = v2s
                v3 = v3s
            else:
                # ZOH-consistent: the slope of u over [t_{k-1}, t_k] is the v held on it,
                # so v_{k-1} is the forward difference available at t_k
                v1 = (uf - u1) / T
                v2 = (u1 - u2) / T
                v3 = (u2 - u3) / T
            if nreg >= nb_:
                psi[0] = -y1 * inv_ys
                psi[1] = -y2 * inv_ys
                psi[2] = v1 * inv_vs
                psi[3] = v2 * inv_vs
                psi[4] = v3 * inv_vs
                msy += ga * (yf * yf - msy)
                msv += ga * (v1 * v1 - msv)
                if (not gate_on) or (msy > gy2 and msv > gv2):
                    gate_open = 1.0
                    e, s = _innovation(P, psi, th, pp, npar, yf * inv_ys)
                    lam = _forgetting(mode, lam0, k0, sigma0, P, npar, e, s)
                    inv_den = 1.0 / (lam + s)
                    inv_lam = 1.0 / lam
                    for r in range(npar):
                        th[r] += pp[r] * inv_den * e
                    if joseph:
                        _joseph_update(P, pp, psi, npar, lam, inv_den, inv_lam)
                    else:
                        _standard_update(P, pp, npar, inv_den, inv_lam)
                    nupd += 1.0
                    ok1, ok2, okk, ostat = _dc_gain_model(th, ys, vs, npar, T)
                    if ostat == ST_OK and ok1 > 0.0 and ok2 > 0.0:
                        vk1, vk2, vkk = ok1, ok2, okk
                        hasv = 1.0
            else:
                nreg += 1.0
            u3 = u2
            u2 = u1
            u1 = uf
            y2 = y1
            y1 = yf
            if vmode:
                v3s = v2s
                v2s = v1s
                v1s = vext[i]
        o = i if full else 0
        out[O_K1][o] = ok1
        out[O_K2][o] = ok2
        out[O_K][o] = okk
        out[O_STATUS][o] = ostat
        out[O_GATE][o] = gate_open
        out[O_PHI][o] = phi
        out[O_PHID][o] = phid
        out[O_LAMBDA][o] = lam
    # --- pack ---
    st[S_FU], st[S_FU + 1], st[S_FY], st[S_FY + 1] = fu0, fu1, fy0, fy1
    st[S_CNT], st[S_NREG] = cnt, nreg
    st[S_U1], st[S_U2], st[S_U3] = u1, u2, u3
    st[S_Y1], st[S_Y2] = y1, y2
    st[S_V1], st[S_V2], st[S_V3] = v1s, v2s, v3s
    st[S_MSY], st[S_MSV] = msy, msv
    for r in range(NPMAX):
        st[S_TH + r] = th[r]
        for c in range(NPMAX):
            st[S_P + NPMAX * r + c] = P[r, c]
    st[S_NUPD] = nupd
    st[S_K1], st[S_K2], st[S_KK], st[S_HASV] = vk1, vk2, vkk, hasv
    st[S_PHI], st[S_PHID], st[S_UPREV], st[S_INIT] = phi, phid, uprev, init
    st[S_LAMBDA] = lam
    for j in range(8):
        st[S_M + j] = fo[j]
    st[S_MK1], st[S_MK2], st[S_MK] = mk1, mk2, mkk
