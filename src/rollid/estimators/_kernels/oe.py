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

from ...lti import foh_advance, foh_sens_advance, free_advance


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
    c0, c1, c2, c3, c4, c5, c6, c7 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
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
                s[j, 0], s[j, 1] = foh_sens_advance(c0, c1, c2, c3, dc[j], s[j, 0], s[j, 1],
                                                    a, b, ui, du)
                dy[i + 1, j] = s[j, 1]
            f00, f10, f01, f11, _ = free_advance(c0, c1, c2, c3, f00, f10, f01, f11)
            fr[i + 1, 0] = f10
            fr[i + 1, 1] = f11
        a, b = foh_advance(c0, c1, c2, c3, c4, c5, c6, c7, a, b, ui, du)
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
    c0, c1, c2, c3, c4, c5, c6, c7 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    for i in range(n - 1):
        ui = u[i]
        a, b = foh_advance(c0, c1, c2, c3, c4, c5, c6, c7, a, b, ui, u[i + 1] - ui)
        f00, f10, f01, f11, _ = free_advance(c0, c1, c2, c3, f00, f10, f01, f11)
        out[i + 1, 0] = b
        out[i + 1, 1] = f10
        out[i + 1, 2] = f11
    return out


@nb.njit(cache=True)
def oe_moments(c, dc, u, x0, s0, du, w, y, bias, act, proj, e_out, xs_out
               ):  # pragma: no cover - compiled
    """The output-error fit's normal equations in one pass, without any n × p array.

    Runs the recursion of :func:`oe_simulate` (state, sensitivities to (k1, k2, k), free
    responses) and the response to ``du`` from rest (the skew's sensitivity), and with
    the residual e = φ̇ + bias − y and the columns
    v = (∂φ̇/∂k1, ∂φ̇/∂k2, ∂φ̇/∂k, 1, free e_0, free e_1, response to du) sums, over the
    samples with weight w_i ≠ 0::

        G = Σ w_i²·v·vᵀ (7, 7),  h = Σ w_i²·v·e (7,),  Σ w_i²·e²

    Columns 3-6 with ``act[j]`` false stay zero (their recursions are skipped).  When
    ``e_out`` has n entries, e (unweighted) is written to it and v·proj (n, m) to
    ``xs_out`` for every sample (the projected sensitivities of the covariance); pass
    empty arrays otherwise.  The sums are scalars (registers), not a small array
    indexed in the loop: about twice as fast.
    """
    n = u.shape[0]
    m = proj.shape[1]
    rows = e_out.shape[0] == n
    a3 = 1.0 if act[3] else 0.0
    free = act[4] or act[5]
    skew = act[6]
    rr = 0.0
    h0 = h1 = h2 = h3 = h4 = h5 = h6 = 0.0
    g00 = g01 = g02 = g03 = g04 = g05 = g06 = 0.0
    g11 = g12 = g13 = g14 = g15 = g16 = 0.0
    g22 = g23 = g24 = g25 = g26 = 0.0
    g33 = g34 = g35 = g36 = 0.0
    g44 = g45 = g46 = 0.0
    g55 = g56 = 0.0
    g66 = 0.0
    a = x0[0]
    b = x0[1]
    p0, q0, p1, q1, p2, q2 = s0[0, 0], s0[0, 1], s0[1, 0], s0[1, 1], s0[2, 0], s0[2, 1]
    c0, c1, c2, c3, c4, c5, c6, c7 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    d0, d1, d2 = dc[0], dc[1], dc[2]
    f00 = 1.0
    f10 = 0.0
    f01 = 0.0
    f11 = 1.0 if free else 0.0
    # the free responses, until they have decayed to exact zeros (then they stay zero)
    live = free
    za = 0.0
    zb = 0.0
    for i in range(n):
        e = b + bias - y[i]
        if rows:
            v = (q0, q1, q2, a3, f10, f11, zb)
            e_out[i] = e
            for k in range(m):
                t = 0.0
                for j in range(7):
                    t += v[j] * proj[j, k]
                xs_out[i, k] = t
        wi = w[i]
        if wi != 0.0:
            w2 = wi * wi
            we = w2 * e
            rr += we * e
            h0 += we * q0
            h1 += we * q1
            h2 += we * q2
            w0 = w2 * q0
            w1 = w2 * q1
            w2_ = w2 * q2
            g00 += w0 * q0
            g01 += w0 * q1
            g02 += w0 * q2
            g11 += w1 * q1
            g12 += w1 * q2
            g22 += w2_ * q2
            if a3 != 0.0:
                h3 += we
                g03 += w0
                g13 += w1
                g23 += w2_
                g33 += w2
            if live:
                w4 = w2 * f10
                w5 = w2 * f11
                h4 += we * f10
                h5 += we * f11
                g04 += w0 * f10
                g05 += w0 * f11
                g14 += w1 * f10
                g15 += w1 * f11
                g24 += w2_ * f10
                g25 += w2_ * f11
                g34 += a3 * w4
                g35 += a3 * w5
                g44 += w4 * f10
                g45 += w4 * f11
                g55 += w5 * f11
            if skew:
                w6 = w2 * zb
                h6 += we * zb
                g06 += w0 * zb
                g16 += w1 * zb
                g26 += w2_ * zb
                g36 += a3 * w6
                g46 += w6 * f10
                g56 += w6 * f11
                g66 += w6 * zb
        if i == n - 1:
            break
        ui = u[i]
        dui = u[i + 1] - ui
        p0, q0 = foh_sens_advance(c0, c1, c2, c3, d0, p0, q0, a, b, ui, dui)
        p1, q1 = foh_sens_advance(c0, c1, c2, c3, d1, p1, q1, a, b, ui, dui)
        p2, q2 = foh_sens_advance(c0, c1, c2, c3, d2, p2, q2, a, b, ui, dui)
        if live:
            # decayed: exact zeros, and no more steps of them
            f00, f10, f01, f11, live = free_advance(c0, c1, c2, c3, f00, f10, f01, f11)
        if skew:
            di = du[i]
            za, zb = foh_advance(c0, c1, c2, c3, c4, c5, c6, c7, za, zb, di, du[i + 1] - di)
        a, b = foh_advance(c0, c1, c2, c3, c4, c5, c6, c7, a, b, ui, dui)
    g = np.empty((7, 7))
    g[0, 0], g[0, 1], g[0, 2], g[0, 3], g[0, 4], g[0, 5], g[0, 6] = \
        g00, g01, g02, g03, g04, g05, g06
    g[1, 1], g[1, 2], g[1, 3], g[1, 4], g[1, 5], g[1, 6] = g11, g12, g13, g14, g15, g16
    g[2, 2], g[2, 3], g[2, 4], g[2, 5], g[2, 6] = g22, g23, g24, g25, g26
    g[3, 3], g[3, 4], g[3, 5], g[3, 6] = g33, g34, g35, g36
    g[4, 4], g[4, 5], g[4, 6] = g44, g45, g46
    g[5, 5], g[5, 6] = g55, g56
    g[6, 6] = g66
    for j in range(7):
        for k in range(j):
            g[j, k] = g[k, j]
    h = np.empty(7)
    h[0], h[1], h[2], h[3], h[4], h[5], h[6] = h0, h1, h2, h3, h4, h5, h6
    return g, h, rr


@nb.njit(cache=True)
def ff_moments(cs, u, x0s, w, y, free):  # pragma: no cover - compiled
    """Normal equations of the linear sub-problem of :func:`free_forced` for P models
    (``cs`` (P, 8) their FOH steps, ``x0s`` (P, 2) their initial states), in one pass:
    with v = (forced φ̇ from x0, 1, free e_0, free e_1) (the free responses only when
    ``free``), G = Σ w²·v·vᵀ (P, 4, 4), h = Σ w²·v·y (P, 4) and Σ w²·y² (scalar sums per
    model, in sample order: a model's numbers do not depend on the others).  The models'
    recursions are independent, so the pass runs them side by side (the start grid's 60:
    one read of the input, loops over the models without branches, 3-5x faster than one
    pass per model).  A model's free responses, once decayed below
    :data:`rollid.lti.FREE_TINY`, are exact zeros (:func:`rollid.lti.free_advance`) and
    add nothing."""
    n = u.shape[0]
    P = cs.shape[0]
    c0, c1, c2, c3 = (cs[:, 0].copy(), cs[:, 1].copy(), cs[:, 2].copy(),
                      cs[:, 3].copy())
    c4, c5, c6, c7 = (cs[:, 4].copy(), cs[:, 5].copy(), cs[:, 6].copy(),
                      cs[:, 7].copy())
    a = x0s[:, 0].copy()
    b = x0s[:, 1].copy()
    f00 = np.ones(P) if free else np.zeros(P)
    f10 = np.zeros(P)
    f01 = np.zeros(P)
    f11 = np.ones(P) if free else np.zeros(P)
    h0 = np.zeros(P)
    h2 = np.zeros(P)
    h3 = np.zeros(P)
    g00 = np.zeros(P)
    g01 = np.zeros(P)
    g02 = np.zeros(P)
    g03 = np.zeros(P)
    g12 = np.zeros(P)
    g13 = np.zeros(P)
    g22 = np.zeros(P)
    g23 = np.zeros(P)
    g33 = np.zeros(P)
    yy = 0.0
    h1 = 0.0
    g11 = 0.0
    n_live = P if free else 0
    for i in range(n):
        wi = w[i]
        if wi != 0.0:
            w2 = wi * wi
            wy = w2 * y[i]
            yy += wy * y[i]
            h1 += wy
            g11 += w2
            for j in range(P):
                bj = b[j]
                wb = w2 * bj
                h0[j] += wy * bj
                g00[j] += wb * bj
                g01[j] += wb
            if n_live:
                for j in range(P):
                    e0 = f10[j]
                    e1 = f11[j]
                    wb = w2 * b[j]
                    h2[j] += wy * e0
                    h3[j] += wy * e1
                    g02[j] += wb * e0
                    g03[j] += wb * e1
                    g12[j] += w2 * e0
                    g13[j] += w2 * e1
                    g22[j] += w2 * e0 * e0
                    g23[j] += w2 * e0 * e1
                    g33[j] += w2 * e1 * e1
        if i == n - 1:
            break
        ui = u[i]
        dui = u[i + 1] - ui
        for j in range(P):
            a[j], b[j] = foh_advance(c0[j], c1[j], c2[j], c3[j], c4[j], c5[j], c6[j],
                                     c7[j], a[j], b[j], ui, dui)
        if n_live:
            n_live = 0
            for j in range(P):
                # a decayed model's zeros stay zeros: stepping them changes nothing
                f00[j], f10[j], f01[j], f11[j], lv = free_advance(
                    c0[j], c1[j], c2[j], c3[j], f00[j], f10[j], f01[j], f11[j])
                n_live += 1 if lv else 0
    g = np.empty((P, 4, 4))
    h = np.empty((P, 4))
    for j in range(P):
        h[j, 0], h[j, 1], h[j, 2], h[j, 3] = h0[j], h1, h2[j], h3[j]
        g[j, 0, 0], g[j, 0, 1], g[j, 0, 2], g[j, 0, 3] = g00[j], g01[j], g02[j], g03[j]
        g[j, 1, 1], g[j, 1, 2], g[j, 1, 3] = g11, g12[j], g13[j]
        g[j, 2, 2], g[j, 2, 3] = g22[j], g23[j]
        g[j, 3, 3] = g33[j]
        for r in range(4):
            for k in range(r):
                g[j, r, k] = g[j, k, r]
    return g, h, yy
