"""Super-twisting observer with uncertainty reconstruction (Tafner et al. 2012, §4).

The friendly class :class:`rollid.estimators.observer.SlidingModeObserver` holds the
equations, the references and the validation; this module is only the per-sample
loop.  All inputs are finite float64 arrays; settings arrive packed in ``par`` and
the whole memory of the estimator lives in the flat ``state`` array, which is
updated in place (the caller passes a copy).
"""

import math

import numba as nb
import numpy as np

# --- layout of ``par`` --------------------------------------------------------------
P_DT = 0
P_K = 1
P_K1N = 2
P_K2N = 3
P_KAPPA1 = 4
P_KAPPA2 = 5
P_IMPLICIT = 6
P_EXT_V = 7  # 1: v supplied by the caller (drive="dudt" with dudt=...)
P_V_LAG = 8  # 1: explicit step uses v of the previous sample (paper's eq. 23 with dv backward)
P_RLS = 9
P_ALIGN = 10  # 0 none, 1 central (O(T²)), 2 quartic (O(T⁴), two samples of latency)
P_FILT_REG = 11
P_LAMBDA = 12
P_GATE = 13
P_WARMUP = 14
P_MIN_UPD = 15
P_DELAY = 16
P_DET_MIN = 17
P_OMEGA = 18
P_P0 = 19
N_PAR = 20

# --- layout of ``state`` ------------------------------------------------------------
S_COUNT = 0
S_ZH1 = 1  # ẑ1 at the last sample
S_ZH2 = 2  # ẑ2 at samples i−1 .. i−4 (newest first)
S_Z1 = 6  # measured z1 at samples i−1 .. i−3
S_U = 9  # u at the last sample
S_V = 10  # v at samples i−1, i−2
S_TH0 = 12
S_TH1 = 13
S_P00 = 14
S_P01 = 15
S_P11 = 16
S_NUPD = 17
S_HAVE = 18  # delayed solver: a solution exists
S_RING_FILL = 19
S_FILT = 20  # 3 channels x n_sections x 2 (direct form II transposed)


def state_size(n_sections, delay):
    """Length of the state vector for ``n_sections`` biquads and a ring of ``delay + 1``."""
    return S_FILT + 6 * n_sections + 3 * (delay + 1)


@nb.njit(cache=True)
def _sos_step(sos, st, base, x):  # pragma: no cover - compiled
    for i in range(sos.shape[0]):
        j = base + 2 * i
        y = sos[i, 0] * x + st[j]
        st[j] = sos[i, 1] * x - sos[i, 4] * y + st[j + 1]
        st[j + 1] = sos[i, 2] * x - sos[i, 5] * y
        x = y
    return x


@nb.njit(cache=True)
def observer_process(u, z1, vext, par, sos, st, out):  # pragma: no cover - compiled
    """Run the observer and the Δ solver over one chunk.

    ``out`` has shape (11, n): k1, k2, ẑ1, ẑ2, e1, raw injection κ2·s, filtered b,
    filtered z1 regressor, filtered ẑ2 regressor, excitation flag, sliding flag.
    """
    T = par[P_DT]
    k = par[P_K]
    k1n = par[P_K1N]
    k2n = par[P_K2N]
    ka1 = par[P_KAPPA1]
    ka2 = par[P_KAPPA2]
    implicit = par[P_IMPLICIT] > 0.5
    ext_v = par[P_EXT_V] > 0.5
    v_lag = par[P_V_LAG] > 0.5
    use_rls = par[P_RLS] > 0.5
    align = int(par[P_ALIGN] + 0.5)
    filt_reg = par[P_FILT_REG] > 0.5
    lam = par[P_LAMBDA]
    gate = par[P_GATE]
    warmup = par[P_WARMUP]
    min_upd = par[P_MIN_UPD]
    m = int(par[P_DELAY])
    det_min = par[P_DET_MIN]
    om = par[P_OMEGA]
    nsec = sos.shape[0]
    fb = S_FILT
    f1 = S_FILT + 2 * nsec
    f2 = S_FILT + 4 * nsec
    ring = S_FILT + 6 * nsec
    nring = m + 1
    # Backward Euler of the linear −k̄2·ẑ2 term keeps the step stable for any T·k̄2.
    c = 1.0 / (1.0 + T * k2n)
    thr = c * T * T * ka2

    n = u.shape[0]
    for i in range(n):
        ui = u[i]
        zi = z1[i]
        cnt = st[S_COUNT]
        if cnt == 0.0:
            # Start on the measurement (e1 = 0) with ẑ2 = 0: the observer then slides from
            # the first step whenever the initial roll acceleration is within Ψ.
            st[S_ZH1] = zi
            for j in range(4):
                st[S_ZH2 + j] = 0.0
            for j in range(3):
                st[S_Z1 + j] = zi
            st[S_U] = ui
            st[S_V] = vext[i] if ext_v else 0.0
            st[S_V + 1] = st[S_V]
            st[S_COUNT] = 1.0
            out[0, i] = np.nan
            out[1, i] = np.nan
            out[2, i] = zi
            out[3, i] = 0.0
            out[4, i] = 0.0
            out[5, i] = 0.0
            out[6, i] = 0.0
            out[7, i] = 0.0
            out[8, i] = 0.0
            out[9, i] = 0.0
            out[10, i] = 1.0
            continue
        zh1 = st[S_ZH1]
        zh2 = st[S_ZH2]
        z1_prev = st[S_Z1]
        v_prev = st[S_V]
        # In x2 = z2 − k·u coordinates the observer is driven by u itself; stepping w with
        # backward Euler is algebraically the same as feeding v = (u_i − u_{i−1})/T, which
        # is exact for a first-order-hold input: no differentiator, no delay.
        vi = vext[i] if ext_v else (ui - st[S_U]) / T

        if implicit:
            zp = c * (zh2 + T * (-k1n * zi + k * vi))
            q = zi - zh1 - T * zp
            if abs(q) <= thr:
                e1 = 0.0
                s = q / thr
                sliding = 1.0
            else:
                sg = 1.0 if q > 0.0 else -1.0
                r = abs(q) - thr
                a = T * ka1
                x = 0.5 * (-a + math.sqrt(a * a + 4.0 * r))
                e1 = sg * x * x
                s = sg
                sliding = 0.0
            zh2_new = zp + c * T * ka2 * s
            zh1_new = zi - e1
            inj = ka2 * s
        else:
            e1p = z1_prev - zh1
            sg = 0.0
            if e1p > 0.0:
                sg = 1.0
            elif e1p < 0.0:
                sg = -1.0
            vv = v_prev if v_lag else vi
            zh1_new = zh1 + T * (zh2 + ka1 * math.sqrt(abs(e1p)) * sg)
            zh2_new = zh2 + T * (-k1n * z1_prev - k2n * zh2 + k * vv + ka2 * sg)
            e1 = zi - zh1_new
            if e1 > 0.0:
                inj = ka2
            elif e1 < 0.0:
                inj = -ka2
            else:
                inj = 0.0
            sliding = 1.0 if e1 == 0.0 else 0.0

        if align > 0:
            # s_{m+½}: the ẑ2 that equals (z1_{m+1} − z1_m)/T on the sliding set, i.e. z2
            # at the half step; implicit: ẑ2_{m+1}, explicit: ẑ2_m.
            off = 0 if implicit else 1
            h0 = zh2_new if off == 0 else zh2
            h1 = st[S_ZH2 + off]
            h2 = st[S_ZH2 + off + 1]
            h3 = st[S_ZH2 + off + 2]
            if align == 1:
                # Common instant t_{i−1}: ż2 by the central second difference, z2 and v
                # by half-step means.  Error O(T²·ω²).
                sp = h0
                sm = h1
                vbar = 0.5 * (v_prev + vi)
                r2 = 0.5 * (sp + sm)
                r1 = z1_prev
            else:
                # Common instant t_{i−2}.  The model integrated against the hat function
                # of width 2T is exact for a first-order-hold input:
                #   z1_{n+1} − 2z1_n + z1_{n−1} = −k1·∫hat·z1 − k2·(∫₀ᵀz1 − ∫₋ᵀ⁰z1)
                #                                 + k·T·(u_{n+1} − u_{n−1})/2,
                # with ∫hat·z1 by Numerov's 1-10-1 weights and the odd integral by the
                # 5-point rule (7/12, −1/24): both O(T⁴).
                sp = h1
                sm = h2
                vbar = 0.5 * (st[S_V + 1] + v_prev)
                r2 = (13.0 * (h1 + h2) - (h0 + h3)) / 24.0
                r1 = (st[S_Z1 + 2] + 10.0 * st[S_Z1 + 1] + z1_prev) / 12.0
            b = (sp - sm) / T - k * vbar + k1n * r1 + k2n * r2
        else:
            b = inj
            r1 = zi
            r2 = zh2_new

        bf = _sos_step(sos, st, fb, b)
        if filt_reg:
            r1f = _sos_step(sos, st, f1, r1)
            r2f = _sos_step(sos, st, f2, r2)
        else:
            r1f = r1
            r2f = r2

        # Regressors scaled so both carry rad/s: θ = (Δ1, Δ2·ω̄) is then well conditioned.
        ph0 = r1f
        ph1 = r2f / om
        y = -bf
        nrm = math.sqrt(ph0 * ph0 + ph1 * ph1)
        excited = 1.0 if (cnt >= warmup and nrm >= gate) else 0.0

        if use_rls:
            if excited > 0.0:
                p00 = st[S_P00]
                p01 = st[S_P01]
                p11 = st[S_P11]
                g0 = p00 * ph0 + p01 * ph1
                g1 = p01 * ph0 + p11 * ph1
                den = lam + ph0 * g0 + ph1 * g1
                g0 /= den
                g1 /= den
                err = y - (ph0 * st[S_TH0] + ph1 * st[S_TH1])
                st[S_TH0] += g0 * err
                st[S_TH1] += g1 * err
                q00 = p00 - g0 * (p00 * ph0 + p01 * ph1)
                q01 = p01 - g0 * (p01 * ph0 + p11 * ph1)
                q11 = p11 - g1 * (p01 * ph0 + p11 * ph1)
                st[S_P00] = q00 / lam
                st[S_P01] = q01 / lam
                st[S_P11] = q11 / lam
                st[S_NUPD] += 1.0
            have = st[S_NUPD] >= min_upd
        else:
            if cnt >= warmup:
                # Ring of m + 1 slots: after writing W entries, the one written m samples
                # (T_u) ago sits in the slot after the current write slot.
                wcount = int(st[S_RING_FILL])
                w = wcount % nring
                if wcount >= m:
                    j = ring + 3 * ((w + 1) % nring)
                    yd = st[j]
                    d0 = st[j + 1]
                    d1 = st[j + 2]
                    nd = math.sqrt(d0 * d0 + d1 * d1)
                    det = ph0 * d1 - ph1 * d0
                    # Conditioning guard on the row-normalised determinant (sine of the
                    # angle between the two regressors); otherwise keep the last solution.
                    if (nrm >= gate and nd >= gate and nrm > 0.0 and nd > 0.0
                            and abs(det) >= det_min * nrm * nd):
                        st[S_TH0] = (y * d1 - ph1 * yd) / det
                        st[S_TH1] = (ph0 * yd - y * d0) / det
                        st[S_HAVE] = 1.0
                j = ring + 3 * w
                st[j] = y
                st[j + 1] = ph0
                st[j + 2] = ph1
                st[S_RING_FILL] = wcount + 1.0
            have = st[S_HAVE] > 0.5

        if have:
            out[0, i] = k1n + st[S_TH0]
            out[1, i] = k2n + st[S_TH1] / om
        else:
            out[0, i] = np.nan
            out[1, i] = np.nan
        out[2, i] = zh1_new
        out[3, i] = zh2_new
        out[4, i] = e1
        out[5, i] = inj
        out[6, i] = bf
        out[7, i] = r1f
        out[8, i] = r2f
        out[9, i] = excited
        out[10, i] = sliding

        for j in range(3, 0, -1):
            st[S_ZH2 + j] = st[S_ZH2 + j - 1]
        st[S_ZH2] = zh2_new
        st[S_Z1 + 2] = st[S_Z1 + 1]
        st[S_Z1 + 1] = st[S_Z1]
        st[S_Z1] = zi
        st[S_ZH1] = zh1_new
        st[S_U] = ui
        st[S_V + 1] = st[S_V]
        st[S_V] = vi
        st[S_COUNT] = cnt + 1.0
