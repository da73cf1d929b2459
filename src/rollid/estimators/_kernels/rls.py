"""Compiled loops of Method 1 (recursive least squares on the discrete roll model).

Layouts of the ``cfg`` and ``state`` vectors are defined here as module
constants (numba folds them into the compiled code) and mirrored by
:mod:`rollid.estimators.rls`, which is the only caller.
"""

import math

import numba as nb
import numpy as np

from .lti import foh_coefficients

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
N_CFG = 23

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
N_STATE = 67

# -- output columns -----------------------------------------------------------
O_K1, O_K2, O_K, O_STATUS, O_GATE, O_PHI, O_PHID, O_LAMBDA = 0, 1, 2, 3, 4, 5, 6, 7
N_OUT = 8

# conversion status codes
ST_OK, ST_NODATA, ST_A0, ST_NEGREAL, ST_UNSTABLE, ST_DCGAIN = 0, 1, 2, 3, 4, 5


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
    den = 1.0 + a1 + a0
    if den == 0.0:
        return nan, nan, nan, ST_DCGAIN
    k0 = (b1 + b0) / den
    return k1, k2, k0 * k1, ST_OK


@nb.njit(cache=True)
def _load_foh(st, k1, k2, k, h):  # pragma: no cover - compiled
    # Exact first-order-hold step of the online roll-angle model, the same as
    # RollModel.simulate, so a converged online φ̂ equals the offline one.
    foh_coefficients(k1, k2, k, h, st[S_M:S_M + 8])
    st[S_MK1] = k1
    st[S_MK2] = k2
    st[S_MK] = k


@nb.njit(cache=True)
def _dc_gain_model(st, ys, vs, npar, T):  # pragma: no cover - compiled
    bsum = 0.0
    for j in range(2, npar):
        bsum += st[S_TH + j]
    # the b-taps only enter through their sum (the DC gain), so fold them into one b1
    return theta_to_continuous(st[S_TH + 0], st[S_TH + 1], bsum * ys / vs, 0.0, T)


@nb.njit(cache=True)
def rls_identifier(u, y, vext, cfg, st, out):  # pragma: no cover - compiled
    """Run the whole Method-1 chain sample by sample; ``st`` is updated in place.

    Per input sample: pre-filter u and y alike, decimate, form the regression
    ψ = [−y_{k−1}, −y_{k−2}, v_{k−1}, v_{k−2}(, v_{k−3})], gate, update θ and P
    with the chosen forgetting, convert to (k1, k2, k), and advance the online
    roll angle with the last valid model.
    """
    n = u.shape[0]
    decim = int(cfg[C_DECIM])
    T = cfg[C_T]
    h = cfg[C_DT]
    mode = int(cfg[C_MODE])
    lam0 = cfg[C_LAM]
    ys = cfg[C_YS]
    vs = cfg[C_VS]
    nb_ = int(cfg[C_NB])
    npar = 2 + nb_
    vmode = cfg[C_VEXT] == 1.0
    psi = np.empty(NPMAX)
    pp = np.empty(NPMAX)
    for i in range(n):
        ui = u[i]
        yi = y[i]
        # --- online roll angle (raw a_y, last valid model or the prior) ---
        if st[S_INIT] == 0.0:
            st[S_INIT] = 1.0
            _load_foh(st, cfg[C_PK1], cfg[C_PK2], cfg[C_PK], h)
            st[S_PHI] = cfg[C_PK] / cfg[C_PK1] * ui
            st[S_PHID] = 0.0
            st[S_UPREV] = ui
            # start the pre-filters at rest on the first sample so no step enters the fit
            st[S_FU + 0] = ui * (1.0 - cfg[C_FB0])
            st[S_FU + 1] = ui * (cfg[C_FB2] - cfg[C_FA2])
            st[S_FY + 0] = yi * (1.0 - cfg[C_FB0])
            st[S_FY + 1] = yi * (cfg[C_FB2] - cfg[C_FA2])
        else:
            if st[S_HASV] == 1.0 and (st[S_K1] != st[S_MK1] or st[S_K2] != st[S_MK2]
                                      or st[S_KK] != st[S_MK]):
                _load_foh(st, st[S_K1], st[S_K2], st[S_KK], h)
            a = st[S_PHI]
            b = st[S_PHID]
            up = st[S_UPREV]
            du = ui - up
            st[S_PHI] = st[S_M + 0] * a + st[S_M + 1] * b + st[S_N + 0] * up + st[S_N + 2] * du
            st[S_PHID] = st[S_M + 2] * a + st[S_M + 3] * b + st[S_N + 1] * up + st[S_N + 3] * du
            st[S_UPREV] = ui
        # --- identical pre-filter on both sides of the regression ---
        uf = cfg[C_FB0] * ui + st[S_FU + 0]
        st[S_FU + 0] = cfg[C_FB1] * ui - cfg[C_FA1] * uf + st[S_FU + 1]
        st[S_FU + 1] = cfg[C_FB2] * ui - cfg[C_FA2] * uf
        yf = cfg[C_FB0] * yi + st[S_FY + 0]
        st[S_FY + 0] = cfg[C_FB1] * yi - cfg[C_FA1] * yf + st[S_FY + 1]
        st[S_FY + 1] = cfg[C_FB2] * yi - cfg[C_FA2] * yf
        gate_open = 0.0
        st[S_CNT] += 1.0
        if st[S_CNT] >= decim or st[S_NREG] == 0.0:
            st[S_CNT] = 0.0
            if vmode:
                # paper: v_{k-j} is the differentiator's output j steps back
                v1 = st[S_V1]
                v2 = st[S_V2]
                v3 = st[S_V3]
            else:
                # ZOH-consistent: the slope of u over [t_{k-1}, t_k] is the v held on it,
                # so v_{k-1} is the forward difference available at t_k
                v1 = (uf - st[S_U1]) / T
                v2 = (st[S_U1] - st[S_U2]) / T
                v3 = (st[S_U2] - st[S_U3]) / T
            if st[S_NREG] >= nb_:
                psi[0] = -st[S_Y1] / ys
                psi[1] = -st[S_Y2] / ys
                psi[2] = v1 / vs
                psi[3] = v2 / vs
                psi[4] = v3 / vs
                yk = yf / ys
                ga = cfg[C_GATE_A]
                st[S_MSY] += ga * (yf * yf - st[S_MSY])
                st[S_MSV] += ga * (v1 * v1 - st[S_MSV])
                update = True
                if cfg[C_GATE] == 1.0:
                    update = (st[S_MSY] > cfg[C_GATE_Y] ** 2) and (st[S_MSV] > cfg[C_GATE_V] ** 2)
                if update:
                    gate_open = 1.0
                    s = 0.0
                    for r in range(npar):
                        acc = 0.0
                        for c in range(npar):
                            acc += st[S_P + NPMAX * r + c] * psi[c]
                        pp[r] = acc
                        s += psi[r] * acc
                    e = yk
                    for r in range(npar):
                        e -= psi[r] * st[S_TH + r]
                    if mode == 0:
                        lam = lam0
                    elif mode == 1:
                        # Bounded-gain forgetting in discrete form: forget only while the
                        # trace of P is below k0, so P can never grow past it.
                        trp = 0.0
                        for r in range(npar):
                            trp += st[S_P + (NPMAX + 1) * r]
                        lam = 1.0 - (1.0 - lam0) * (1.0 - trp / cfg[C_K0])
                        lam = min(max(lam, lam0), 1.0)
                    else:
                        # Fortescue et al. (1981): keep the a-posteriori information constant;
                        # clamped so that a large residual cannot wipe the memory at once.
                        lam = 1.0 - e * e / (cfg[C_SIGMA0] * (1.0 + s))
                        lam = min(max(lam, lam0), 1.0)
                    den = lam + s
                    for r in range(npar):
                        st[S_TH + r] += pp[r] / den * e
                    for r in range(npar):
                        for c in range(r, npar):
                            # symmetric by construction, so round-off cannot make it drift
                            m = (st[S_P + NPMAX * r + c] - pp[r] * pp[c] / den) / lam
                            st[S_P + NPMAX * r + c] = m
                            st[S_P + NPMAX * c + r] = m
                    st[S_LAMBDA] = lam
                    st[S_NUPD] += 1.0
                    k1, k2, kk, status = _dc_gain_model(st, ys, vs, npar, T)
                    if status == ST_OK and k1 > 0.0 and k2 > 0.0:
                        st[S_K1] = k1
                        st[S_K2] = k2
                        st[S_KK] = kk
                        st[S_HASV] = 1.0
            else:
                st[S_NREG] += 1.0
            st[S_U3] = st[S_U2]
            st[S_U2] = st[S_U1]
            st[S_U1] = uf
            st[S_Y2] = st[S_Y1]
            st[S_Y1] = yf
            if vmode:
                st[S_V3] = st[S_V2]
                st[S_V2] = st[S_V1]
                st[S_V1] = vext[i]
        # --- outputs ---
        if st[S_NUPD] > 0.0:
            k1, k2, kk, status = _dc_gain_model(st, ys, vs, npar, T)
            out[i, O_STATUS] = status
        else:
            k1 = k2 = kk = np.nan
            out[i, O_STATUS] = ST_NODATA
        out[i, O_K1] = k1
        out[i, O_K2] = k2
        out[i, O_K] = kk
        out[i, O_GATE] = gate_open
        out[i, O_PHI] = st[S_PHI]
        out[i, O_PHID] = st[S_PHID]
        out[i, O_LAMBDA] = st[S_LAMBDA]


@nb.njit(cache=True)
def rls_update_bare(psi, y, theta, P, lam):  # pragma: no cover - compiled
    """The textbook 4-parameter RLS update (eq. 18) over rows of ``psi``, in place.

    Used by the speed benchmark to measure the recursion alone.
    """
    n = y.shape[0]
    pp = np.empty(4)
    for i in range(n):
        s = 0.0
        for r in range(4):
            acc = 0.0
            for c in range(4):
                acc += P[r, c] * psi[i, c]
            pp[r] = acc
            s += psi[i, r] * acc
        e = y[i]
        for r in range(4):
            e -= psi[i, r] * theta[r]
        den = lam + s
        for r in range(4):
            theta[r] += pp[r] / den * e
        for r in range(4):
            for c in range(4):
                P[r, c] = (P[r, c] - pp[r] * pp[c] / den) / lam
    return theta
