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
P_ALIGN = 10  # 0 none, 1 central (O(T²)), 2 quartic (O(T⁴) for a first-order-hold input),
#              3 smooth (O(T⁴) for a smooth input); 2 and 3: two samples of latency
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
S_TAG = 20  # layout tag: STATE_TAG, so a state of another layout is refused
S_V3 = 21  # v at sample i−3 (align="smooth")
S_FILT = 22  # 3 channels x n_sections x 2 (direct form II transposed)
#: changes whenever the state layout does (the number is the layout's version; untagged
#: states, before the tag, had the filters at 20; version 1 had them at 21, without S_V3)
STATE_TAG = 2.0


def state_size(n_sections, delay):
    """Length of the state vector for ``n_sections`` biquads and a ring of ``delay + 1``."""
    return S_FILT + 6 * n_sections + 3 * (delay + 1)


# weights of align="smooth" (_injection)
C13_24 = 13.0 / 24.0
C1_24 = 1.0 / 24.0
C1_12 = 1.0 / 12.0
C10_12 = 10.0 / 12.0

# Low-pass cascades of up to this many biquads (Butterworth order ≤ 8) run on scalars.
MAX_SECTIONS = 4


@nb.njit(cache=True)
def _biquad(b0, b1, b2, a1, a2, s0, s1, x):  # pragma: no cover - compiled
    """One direct-form-II-transposed section (a0 = 1): (y, new s0, new s1)."""
    y = b0 * x + s0
    return y, b1 * x - a1 * y + s1, b2 * x - a2 * y


@nb.njit(cache=True)
def _cascade(nsec, cf, s, x):  # pragma: no cover - compiled
    """``x`` through ``nsec`` ≤ 4 sections; ``cf`` holds (b0, b1, b2, a1, a2) per section and
    ``s`` the two states per section, both as tuples so that the whole filter stays in
    registers (an array would be reloaded at every sample, see ``observer_process``)."""
    s0, s1, s2, s3, s4, s5, s6, s7 = s
    x, s0, s1 = _biquad(cf[0], cf[1], cf[2], cf[3], cf[4], s0, s1, x)
    if nsec > 1:
        x, s2, s3 = _biquad(cf[5], cf[6], cf[7], cf[8], cf[9], s2, s3, x)
        if nsec > 2:
            x, s4, s5 = _biquad(cf[10], cf[11], cf[12], cf[13], cf[14], s4, s5, x)
            if nsec > 3:
                x, s6, s7 = _biquad(cf[15], cf[16], cf[17], cf[18], cf[19], s6, s7, x)
    return x, (s0, s1, s2, s3, s4, s5, s6, s7)


@nb.njit(cache=True)
def _load_filter(st, base, nsec):  # pragma: no cover - compiled
    v = np.zeros(2 * MAX_SECTIONS)
    for j in range(2 * nsec):
        v[j] = st[base + j]
    return (v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7])


@nb.njit(cache=True)
def _store_filter(st, base, nsec, s):  # pragma: no cover - compiled
    for j in range(2 * nsec):
        st[base + j] = s[j]


@nb.njit(cache=True)
def observer_process(u, z1, vext, par, sos, st, out):  # pragma: no cover - compiled
    """Run the observer and the Δ solver over one chunk.

    ``out`` is a tuple of 11 arrays of length n: k1, k2, ẑ1, ẑ2, e1, raw injection κ2·s,
    filtered b, filtered z1 regressor, filtered ẑ2 regressor, excitation flag, sliding
    flag (separate arrays, so the caller hands them out without copying rows).
    """
    implicit = par[P_IMPLICIT] > 0.5
    ext_v = par[P_EXT_V] > 0.5
    v_lag = par[P_V_LAG] > 0.5
    use_rls = par[P_RLS] > 0.5
    align = int(par[P_ALIGN] + 0.5)
    filt_reg = par[P_FILT_REG] > 0.5
    # _run is inlined at each call: with the switches as constants the compiler drops the
    # unused branches from the loop (about 15 % faster for the default and the paper's
    # recipe); other combinations share the generic copy.
    if implicit and not ext_v and align == 1 and filt_reg and use_rls:
        _run(u, z1, vext, par, sos, st, out, True, False, False, True, 1, True)
    elif implicit and not ext_v and align == 3 and filt_reg and use_rls:
        _run(u, z1, vext, par, sos, st, out, True, False, False, True, 3, True)
    elif not implicit and align == 0 and not filt_reg and not use_rls and v_lag:
        _run(u, z1, vext, par, sos, st, out, False, ext_v, True, False, 0, False)
    else:
        _run(u, z1, vext, par, sos, st, out, implicit, ext_v, v_lag, use_rls, align, filt_reg)


@nb.njit(inline="always")
def _implicit_step(zh1, zh2, zi, vi, c, T, k1n, k, thr, a, ctk, ka2):  # pragma: no cover
    """One super-twisting step of eq. 23 discretised implicitly (backward Euler with the
    set-valued sign, Acary & Brogliato 2010).

    Returns (ẑ1⁺, ẑ2⁺, e1⁺, κ2·s, sliding): the predictor ẑ2ᵖ, the sliding test
    |q| ≤ c·T²·κ2, and outside it the one square root of the closed-form solution.
    """
    zp = c * (zh2 + T * (-k1n * zi + k * vi))
    q = zi - zh1 - T * zp
    if abs(q) <= thr:
        e1 = 0.0
        s = q / thr
        sliding = 1.0
    else:
        sg = 1.0 if q > 0.0 else -1.0
        r = abs(q) - thr
        x = 0.5 * (-a + math.sqrt(a * a + 4.0 * r))
        e1 = sg * x * x
        s = sg
        sliding = 0.0
    zh2_new = zp + ctk * s
    zh1_new = zi - e1
    return zh1_new, zh2_new, e1, ka2 * s, sliding


@nb.njit(inline="always")
def _explicit_step(zh1, zh2, z1_prev, zi, vv, T, ka1, ka2, k1n, k2n, k):  # pragma: no cover
    """One explicit-Euler super-twisting step as printed (eq. 23), and its injection."""
    e1p = z1_prev - zh1
    sg = 0.0
    if e1p > 0.0:
        sg = 1.0
    elif e1p < 0.0:
        sg = -1.0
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
    return zh1_new, zh2_new, e1, inj, sliding


@nb.njit(inline="always")
def _injection(align, off, inj, zi, zh2_new, h1s, h2s, h3s, h4s, v_prev, vi, v2s, v3s,
               z1_prev, z1b, z1c, T, k, k1n, k2n):  # pragma: no cover - compiled
    """The equivalent injection b and its regressors (r1, r2) (eq. 30; aligned or bare)."""
    if align > 0:
        # s_{m+½}: the ẑ2 that equals (z1_{m+1} − z1_m)/T on the sliding set, i.e. z2
        # at the half step; implicit: ẑ2_{m+1}, explicit: ẑ2_m.
        if off == 0:
            h0, h1, h2, h3 = zh2_new, h1s, h2s, h3s
        else:
            h0, h1, h2, h3 = h1s, h2s, h3s, h4s
        if align == 1:
            # Common instant t_{i−1}: ż2 by the central second difference, z2 and v
            # by half-step means.  Error O(T²·ω²).
            sp = h0
            sm = h1
            vbar = 0.5 * (v_prev + vi)
            r2 = 0.5 * (sp + sm)
            r1 = z1_prev
        elif align == 3:
            # Common instant t_{i−2}, every term under the operator 1 + T²D²/12 of the
            # hat-function integral (quartic below) for a smooth input: ⟨z1⟩ by
            # Numerov's 1-10-1 weights, ⟨z2⟩ and ⟨u̇⟩ by the 5-point rule (13, −1)/24 on
            # the half-step values s and v_m = (u_m − u_{m−1})/T.  The plain mean
            # (u_{n+1} − u_{n−1})/(2T) of the quartic rule is (1 + T²D²/6)·u̇: an O(T²)
            # error unless u is linear between samples.  Products by constants instead
            # of divisions (this rule has no older digest to keep): with the three
            # divisions the default's loop was 6 % slower than "central", now as fast.
            sp = h1
            sm = h2
            vbar = C13_24 * (v2s + v_prev) - C1_24 * (v3s + vi)
            r2 = C13_24 * (h1 + h2) - C1_24 * (h0 + h3)
            r1 = C1_12 * (z1c + z1_prev) + C10_12 * z1b
        else:
            # Common instant t_{i−2}.  The model integrated against the hat function
            # of width 2T is exact for a first-order-hold input:
            #   z1_{n+1} − 2z1_n + z1_{n−1} = −k1·∫hat·z1 − k2·(∫₀ᵀz1 − ∫₋ᵀ⁰z1)
            #                                 + k·T·(u_{n+1} − u_{n−1})/2,
            # with ∫hat·z1 by Numerov's 1-10-1 weights and the odd integral by the
            # 5-point rule (7/12, −1/24): both O(T⁴).
            sp = h1
            sm = h2
            vbar = 0.5 * (v2s + v_prev)
            r2 = (13.0 * (h1 + h2) - (h0 + h3)) / 24.0
            r1 = (z1c + 10.0 * z1b + z1_prev) / 12.0
        b = (sp - sm) / T - k * vbar + k1n * r1 + k2n * r2
    else:
        b = inj
        r1 = zi
        r2 = zh2_new
    return b, r1, r2


@nb.njit(inline="always")
def _rls_update(ph0, ph1, y, th0, th1, p00, p01, p11, lam, lam_one):  # pragma: no cover
    """Two-parameter RLS step for Δ = (Δ1, Δ2·ω̄) on the regressors (ph0, ph1): the least
    squares that replaces the paper's delayed 2×2 solve of eq. 33."""
    g0 = p00 * ph0 + p01 * ph1
    g1 = p01 * ph0 + p11 * ph1
    den = lam + ph0 * g0 + ph1 * g1
    g0n = g0 / den
    g1n = g1 / den
    err = y - (ph0 * th0 + ph1 * th1)
    th0 += g0n * err
    th1 += g1n * err
    # (p·φ) is g0, g1 before the division, as in the textbook form.
    q00 = p00 - g0n * g0
    q01 = p01 - g0n * g1
    q11 = p11 - g1n * g1
    if lam_one:
        return th0, th1, q00, q01, q11
    return th0, th1, q00 / lam, q01 / lam, q11 / lam


@nb.njit(inline="always")
def _drive_rate(ext_v, vext, i, ui, u_prev, T):  # pragma: no cover - compiled
    """v = u̇ at sample i, the observer's drive.

    In x2 = z2 − k·u coordinates the observer is driven by u itself; stepping w with
    backward Euler is algebraically the same as feeding v = (u_i − u_{i−1})/T, which is
    exact for a first-order-hold input: no differentiator, no delay (unless the caller
    supplies v, ``drive="dudt"``)."""
    return vext[i] if ext_v else (ui - u_prev) / T


@nb.njit(inline="always")
def _gate_bounds(gate):  # pragma: no cover - compiled
    """(g_lo, g_hi) around gate²: √ is monotone, so ‖φ‖² ≥ g_hi ⇒ ‖φ‖ ≥ gate and
    ‖φ‖² < g_lo ⇒ ‖φ‖ < gate exactly (both bounds verified here); only in the thin band
    between them does :func:`_excited` take the root."""
    g_hi = gate * gate * (1.0 + 1e-6)
    if not math.sqrt(g_hi) >= gate:
        g_hi = np.inf
    g_lo = gate * gate * (1.0 - 1e-6)
    if not math.sqrt(g_lo) < gate:
        g_lo = -1.0
    return g_lo, g_hi


@nb.njit(inline="always")
def _excited(cnt, warmup, n2, g_lo, g_hi, gate):  # pragma: no cover - compiled
    """1.0 when the regressor norm ‖φ‖ (squared: ``n2``) reaches the excitation gate after
    the warm-up, else 0.0."""
    if cnt >= warmup:
        if n2 >= g_hi:
            return 1.0
        if not n2 < g_lo and math.sqrt(n2) >= gate:
            return 1.0
    return 0.0


@nb.njit(inline="always")
def _delayed_solve(st, ring, w, wr, wcount, m, nring, y, ph0, ph1, n2, gate, det_min,
                   th0, th1, have_f):  # pragma: no cover - compiled
    """The paper's delayed 2×2 solve of eq. 33: this sample's row (y, φ) against the one
    written m samples (T_u) ago, then this row into the ring.

    Returns (θ0, θ1, have, solved, wcount, w, wr); ``solved`` says θ changed.  The ring of
    m + 1 slots lives in ``st``: after W writes, the row written m samples ago sits in the
    slot after the current write slot ``w`` (``wr``), advanced without a modulo.
    """
    solved = False
    if wcount >= m:
        nrm = math.sqrt(n2)
        j = ring + 3 * wr
        yd = st[j]
        d0 = st[j + 1]
        d1 = st[j + 2]
        nd = math.sqrt(d0 * d0 + d1 * d1)
        det = ph0 * d1 - ph1 * d0
        # Conditioning guard on the row-normalised determinant (sine of the angle between
        # the two regressors); otherwise keep the last solution.
        if (nrm >= gate and nd >= gate and nrm > 0.0 and nd > 0.0
                and abs(det) >= det_min * nrm * nd):
            th0 = (y * d1 - ph1 * yd) / det
            th1 = (ph0 * yd - y * d0) / det
            have_f = 1.0
            solved = True
    j = ring + 3 * w
    st[j] = y
    st[j + 1] = ph0
    st[j + 2] = ph1
    wcount += 1
    w = wr
    wr = w + 1 if w + 1 < nring else 0
    return th0, th1, have_f, solved, wcount, w, wr


@nb.njit(inline="always")
def _coefficients(sos, nsec):  # pragma: no cover - compiled
    """The low-pass cascade's (b0, b1, b2, a1, a2) per section as one 20-tuple (unused
    sections 0), so that the coefficients stay in registers in the loop."""
    cfa = np.zeros(5 * MAX_SECTIONS)
    for i in range(nsec):
        cfa[5 * i] = sos[i, 0]
        cfa[5 * i + 1] = sos[i, 1]
        cfa[5 * i + 2] = sos[i, 2]
        cfa[5 * i + 3] = sos[i, 4]
        cfa[5 * i + 4] = sos[i, 5]
    return (cfa[0], cfa[1], cfa[2], cfa[3], cfa[4], cfa[5], cfa[6], cfa[7], cfa[8], cfa[9],
            cfa[10], cfa[11], cfa[12], cfa[13], cfa[14], cfa[15], cfa[16], cfa[17], cfa[18],
            cfa[19])


@nb.njit(inline="always")
def _unpack(st):  # pragma: no cover - compiled
    """The scalar memory of the observer out of ``st`` (layout above): count, ẑ1, ẑ2 at
    i−1..i−4, z1 at i−1..i−3, u, v at i−1, i−2, θ, P, updates, have, ring fill."""
    return (st[S_COUNT], st[S_ZH1],
            st[S_ZH2], st[S_ZH2 + 1], st[S_ZH2 + 2], st[S_ZH2 + 3],
            st[S_Z1], st[S_Z1 + 1], st[S_Z1 + 2],
            st[S_U], st[S_V], st[S_V + 1],
            st[S_TH0], st[S_TH1], st[S_P00], st[S_P01], st[S_P11],
            st[S_NUPD], st[S_HAVE], int(st[S_RING_FILL]))


@nb.njit(inline="always")
def _pack(st, cnt, zh1, h1s, h2s, h3s, h4s, z1a, z1b, z1c, u_prev, v1s, v2s, th0, th1,
          p00, p01, p11, nupd, have_f, wcount):  # pragma: no cover - compiled
    """The inverse of :func:`_unpack`."""
    st[S_COUNT] = cnt
    st[S_ZH1] = zh1
    st[S_ZH2], st[S_ZH2 + 1], st[S_ZH2 + 2], st[S_ZH2 + 3] = h1s, h2s, h3s, h4s
    st[S_Z1], st[S_Z1 + 1], st[S_Z1 + 2] = z1a, z1b, z1c
    st[S_U] = u_prev
    st[S_V], st[S_V + 1] = v1s, v2s
    st[S_TH0], st[S_TH1] = th0, th1
    st[S_P00], st[S_P01], st[S_P11] = p00, p01, p11
    st[S_NUPD] = nupd
    st[S_HAVE] = have_f
    st[S_RING_FILL] = float(wcount)


@nb.njit(inline="always")
def _emit(out, i, k1, k2, zh1, zh2, e1, inj, bf, r1f, r2f, excited,
          sliding):  # pragma: no cover - compiled
    """Sample i of the 11 output arrays (see :func:`observer_process`)."""
    o_k1, o_k2, o_zh1, o_zh2, o_e1, o_inj, o_bf, o_r1f, o_r2f, o_exc, o_sl = out
    o_k1[i] = k1
    o_k2[i] = k2
    o_zh1[i] = zh1
    o_zh2[i] = zh2
    o_e1[i] = e1
    o_inj[i] = inj
    o_bf[i] = bf
    o_r1f[i] = r1f
    o_r2f[i] = r2f
    o_exc[i] = excited
    o_sl[i] = sliding


@nb.njit(inline="always")
def _run(u, z1, vext, par, sos, st, out, implicit, ext_v, v_lag, use_rls, align,
         filt_reg):  # pragma: no cover - compiled
    """The loop of :func:`observer_process`, with its switches as arguments.

    Per sample, in the paper's order: the drive v (:func:`_drive_rate`), the
    super-twisting step of eq. 23 (:func:`_implicit_step` or :func:`_explicit_step`), the
    equivalent injection of eq. 30 (:func:`_injection`), its low-pass (:func:`_cascade`),
    the excitation gate (:func:`_excited`) and the parameter update (:func:`_rls_update`,
    or the delayed solve of eq. 33, :func:`_delayed_solve`).

    The state is unpacked into local scalars (filter states and coefficients into
    tuples) for the loop and packed back at the end: held in ``st``, which may alias
    ``out`` and the inputs, every value would be reloaded from memory at each sample
    (about 2× slower).  Only the ring of the delayed solver stays in ``st``; its
    entries are read m samples after they are written, so they live in memory anyway.
    The arithmetic is the same, operation for operation, as the array version, so the
    results are bit-identical.
    """
    T = par[P_DT]
    k = par[P_K]
    k1n = par[P_K1N]
    k2n = par[P_K2N]
    ka1 = par[P_KAPPA1]
    ka2 = par[P_KAPPA2]
    lam = par[P_LAMBDA]
    # x / 1.0 == x exactly, so the growing window (λ = 1, the default) skips three
    # divisions that sit on the covariance's loop-carried dependency chain.
    lam_one = lam == 1.0
    gate = par[P_GATE]
    warmup = par[P_WARMUP]
    min_upd = par[P_MIN_UPD]
    m = int(par[P_DELAY])
    det_min = par[P_DET_MIN]
    om = par[P_OMEGA]
    nsec = sos.shape[0]
    if nsec > MAX_SECTIONS:
        raise ValueError("observer_process: at most 4 second-order sections")
    fb = S_FILT
    f1 = S_FILT + 2 * nsec
    f2 = S_FILT + 4 * nsec
    ring = S_FILT + 6 * nsec
    nring = m + 1
    # Backward Euler of the linear −k̄2·ẑ2 term keeps the step stable for any T·k̄2.
    c = 1.0 / (1.0 + T * k2n)
    thr = c * T * T * ka2
    ctk = c * T * ka2  # == the left-to-right product c·T·κ2 of the update below
    a = T * ka1
    off = 0 if implicit else 1
    g_lo, g_hi = _gate_bounds(gate)
    nan = np.nan

    cf = _coefficients(sos, nsec)
    (cnt, zh1, h1s, h2s, h3s, h4s, z1a, z1b, z1c, u_prev, v1s, v2s, th0, th1,
     p00, p01, p11, nupd, have_f, wcount) = _unpack(st)
    v3s = st[S_V3]
    # Ring write slot w = wcount mod (m + 1) and the slot after it.
    w = wcount % nring
    wr = w + 1 if w + 1 < nring else 0
    sb = _load_filter(st, fb, nsec)
    s1f = _load_filter(st, f1, nsec)
    s2f = _load_filter(st, f2, nsec)
    # The reported (k1, k2) only change with θ: kept up to date at each update, which
    # saves a division at the samples without one.
    ok1 = k1n + th0
    ok2 = k2n + th1 / om

    n = u.shape[0]
    # outputs of one sample (SlidingModeObserver.final_only): each sample overwrites the
    # last (11 stores into one line instead of 11 streams: ~10 % of the loop at 1 kHz)
    full = out[0].shape[0] == n
    start = 0
    if n > 0 and cnt == 0.0:
        # Start on the measurement (e1 = 0) with ẑ2 = 0: the observer then slides from
        # the first step whenever the initial roll acceleration is within Ψ.  Peeled off
        # the loop so that the loop carries no start-up branch.
        zi = z1[0]
        zh1 = zi
        h1s = h2s = h3s = h4s = 0.0
        z1a = z1b = z1c = zi
        u_prev = u[0]
        v1s = vext[0] if ext_v else 0.0
        v2s = v1s
        v3s = v1s
        cnt = 1.0
        _emit(out, 0, nan, nan, zi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        start = 1
    for i in range(start, n):
        ui = u[i]
        zi = z1[i]
        zh2 = h1s
        z1_prev = z1a
        v_prev = v1s
        vi = _drive_rate(ext_v, vext, i, ui, u_prev, T)

        # eq. 23: the super-twisting correction
        if implicit:
            zh1_new, zh2_new, e1, inj, sliding = _implicit_step(
                zh1, zh2, zi, vi, c, T, k1n, k, thr, a, ctk, ka2)
        else:
            vv = v_prev if v_lag else vi
            zh1_new, zh2_new, e1, inj, sliding = _explicit_step(
                zh1, zh2, z1_prev, zi, vv, T, ka1, ka2, k1n, k2n, k)

        # eq. 30: the equivalent injection b = Δ1·z1 + Δ2·z2 and its regressors, low-passed
        b, r1, r2 = _injection(align, off, inj, zi, zh2_new, h1s, h2s, h3s, h4s, v_prev, vi,
                               v2s, v3s, z1_prev, z1b, z1c, T, k, k1n, k2n)
        bf, sb = _cascade(nsec, cf, sb, b)
        if filt_reg:
            r1f, s1f = _cascade(nsec, cf, s1f, r1)
            r2f, s2f = _cascade(nsec, cf, s2f, r2)
        else:
            r1f = r1
            r2f = r2

        # Parameter update. Regressors scaled so both carry rad/s: θ = (Δ1, Δ2·ω̄) is then
        # well conditioned.
        ph0 = r1f
        ph1 = r2f / om
        y = -bf
        n2 = ph0 * ph0 + ph1 * ph1
        excited = _excited(cnt, warmup, n2, g_lo, g_hi, gate)
        if use_rls:
            if excited > 0.0:
                th0, th1, p00, p01, p11 = _rls_update(ph0, ph1, y, th0, th1, p00, p01, p11,
                                                      lam, lam_one)
                nupd += 1.0
                ok1 = k1n + th0
                ok2 = k2n + th1 / om
            have = nupd >= min_upd
        else:
            if cnt >= warmup:
                th0, th1, have_f, solved, wcount, w, wr = _delayed_solve(
                    st, ring, w, wr, wcount, m, nring, y, ph0, ph1, n2, gate, det_min,
                    th0, th1, have_f)
                if solved:
                    ok1 = k1n + th0
                    ok2 = k2n + th1 / om
            have = have_f > 0.5

        if have:
            k1_out = ok1
            k2_out = ok2
        else:
            k1_out = nan
            k2_out = nan
        _emit(out, i if full else 0, k1_out, k2_out, zh1_new, zh2_new, e1, inj, bf, r1f,
              r2f, excited, sliding)

        h4s, h3s, h2s, h1s = h3s, h2s, h1s, zh2_new
        z1c, z1b, z1a = z1b, z1a, zi
        zh1 = zh1_new
        u_prev = ui
        v3s, v2s, v1s = v2s, v1s, vi
        cnt = cnt + 1.0

    _pack(st, cnt, zh1, h1s, h2s, h3s, h4s, z1a, z1b, z1c, u_prev, v1s, v2s, th0, th1,
          p00, p01, p11, nupd, have_f, wcount)
    st[S_V3] = v3s
    _store_filter(st, fb, nsec, sb)
    _store_filter(st, f1, nsec, s1f)
    _store_filter(st, f2, nsec, s2f)


@nb.njit(cache=True)
def covariance_rows(ex, z1, z2, inj, om, lam, n_ok, first, q, p0, p1, b, ok, count,
                    sums):  # pragma: no cover - compiled
    """One chunk of :class:`rollid.estimators.observer.CovarianceRows` in one pass: the
    injection regression's rows (p0, p1, b: zero where the sample did not enter), the
    entered flag and the running count of updates at every ``q``-th sample from the
    chunk's sample ``first`` (into ``ok``, ``count``), and the sums into ``sums`` =
    [Σp0², Σp0·p1, Σp1², Σb·p0, Σb·p1, Σb², H00, H01, H11] with H = λ·H + φ·φᵀ at each
    update.  Returns the updates in the chunk.  (The same sums as numpy's products over
    the chunk, in another order: rounding only.)"""
    n = ex.shape[0]
    g00 = g01 = g11 = gb0 = gb1 = bb = 0.0
    h00, h01, h11 = sums[6], sums[7], sums[8]
    lam_one = lam == 1.0
    cnt = n_ok
    j = 0
    for i in range(n):
        x0 = z1[i]
        x1 = z2[i]
        bi = inj[i]
        if ex[i] > 0.5 and math.isfinite(x0) and math.isfinite(x1) and math.isfinite(bi):
            x1 = x1 / om
            cnt += 1
            g00 += x0 * x0
            g01 += x0 * x1
            g11 += x1 * x1
            gb0 += bi * x0
            gb1 += bi * x1
            bb += bi * bi
            if lam_one:
                h00 += x0 * x0
                h01 += x0 * x1
                h11 += x1 * x1
            else:
                h00 = lam * h00 + x0 * x0
                h01 = lam * h01 + x0 * x1
                h11 = lam * h11 + x1 * x1
            kk = True
        else:
            x0 = x1 = bi = 0.0
            kk = False
        p0[i] = x0
        p1[i] = x1
        b[i] = bi
        if i == first + j * q:
            ok[j] = kk
            count[j] = cnt
            j += 1
    sums[0] += g00
    sums[1] += g01
    sums[2] += g11
    sums[3] += gb0
    sums[4] += gb1
    sums[5] += bb
    sums[6], sums[7], sums[8] = h00, h01, h11
    return cnt - n_ok
