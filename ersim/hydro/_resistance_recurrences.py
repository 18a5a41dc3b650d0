"""Twin-multipole recurrences for the far-field series of the two-sphere resistance functions.

Jeffrey & Onishi (1984, J. Fluid Mech. 139, 261; "JO") and Jeffrey (1992, Phys. Fluids A 4, 16; "J92")
expand each resistance function of two spheres of radii a and b = lambda a at centre distance r in
powers of a/r and b/r.  The coefficients P_npq, V_npq, Q_npq (n: degree of the surface harmonic,
p and q: powers of a/r and b/r) obey linear recurrences in which every term has a smaller p + q, so they
are computed in order of increasing p + q.  For equal spheres (lambda = 1) the coefficient of s^-k
(s = r/a) in a resistance function is  sum_q P_{n,k-q,q}  (times a constant factor), see
:func:`series_coefficients`.  The recurrences used (as restated, with corrections, by Townsend 2023,
arXiv:1802.08226, Eqs. 5-8 and 18, and Ichiki, Kobryn & Kovalenko 2013, J. Eng. Math.) are, with C(m, j)
the binomial coefficient:

axisymmetric ("X") family, JO Section 3 (X^A, X^G) and J92 / Ichiki et al. Eq. 104 (X^M, started at n = 2):
    P_npq = sum_{s=1}^{q} C(n+s, n) [ n(2n+1)(2ns-n-s+2) / (2(n+1)(2s-1)(n+s)) P_{s,q-s,p-n+1}
            - n(2n-1)/(2(n+1)) P_{s,q-s,p-n-1} - n(4n^2-1)/(2(n+1)(2s+1)) V_{s,q-s-2,p-n+1} ]
    V_npq = P_npq - 2n/((n+1)(2n+3)) sum_{s=1}^{q} C(n+s, n) P_{s,q-s,p-n-1}

transverse ("Y") family, JO Eqs. 4.6-4.11 (Y^A, Y^B, Y^G), JO Eqs. 7.3-7.5 (Y^C, Y^H), J92 Eq. 58 (Y^M):
    P_npq = sum_{s=1}^{q} C(n+s, n+1) [ (2n+1)/(2(n+1)) (3(n+s) - (ns+1)(2ns-s-n+2)) / (s(n+s)(2s-1))
            P_{s,q-s,p-n+1} + n(2n-1)/(2(n+1)) P_{s,q-s,p-n-1}
            + n(4n^2-1)/(2(n+1)(2s+1)) V_{s,q-s-2,p-n+1} - 2(4n^2-1)/(3(n+1)) Q_{s,q-s-1,p-n+1} ]
    Q_npq = sum_{s=1}^{q} C(n+s, n+1) [ s/(n+1) Q_{s,q-s-1,p-n} - 3/(2ns(n+1)) P_{s,q-s,p-n} ]
    V_npq = P_npq + 2n/((n+1)(2n+3)) sum_{s=1}^{q} C(n+s, n+1) P_{s,q-s,p-n-1}

Z^M family, J92 Eqs. 73-76 (sums from s = 2, binomial C(n+s, n+2)):
    P_npq = sum_s C(n+s, n+2) [ -2(2n+1)(2n-1)/(n+1) Q_{s,q-s-1,p-n+1}
            + n(2n+1)(2n-1)/(2(n+1)(2s+1)) V_{s,q-s-2,p-n+1}
            + (2n+1)/(n+1) (ns(n+s-2ns-2) - 4(2ns-4s-4n+2)) / (2s(n+s)(2s-1)) P_{s,q-s,p-n+1}
            + n(2n-1)/(2(n+1)) P_{s,q-s,p-n-1} ]
    Q_npq = sum_s C(n+s, n+2) [ s/(n+1) Q_{s,q-s-1,p-n} - 2/(ns(n+1)) P_{s,q-s,p-n} ]
    V_npq = P_npq + 2n/((n+1)(2n+3)) sum_s C(n+s, n+2) P_{s,q-s,p-n-1}

Entries with a negative index vanish; the starting values at p = q = 0 are given per family.
Coefficients are computed for n + p + q <= K (all that the outputs up to order K - n need).
"""

from __future__ import annotations

import numba
import numpy as np


def _binomials(top: int) -> np.ndarray:
    """Pascal's triangle C(m, j) for 0 <= j <= m <= top as a float64 (top+1, top+1) array."""
    table = np.zeros((top + 1, top + 1))
    table[:, 0] = 1.0
    for m in range(1, top + 1):
        table[m, 1 : m + 1] = table[m - 1, 0:m] + table[m - 1, 1 : m + 1]
    return table


# Storage: a coefficient X_npq lives at X[q, n + p, n], so that the sums over s of X_{s, j-s, i}
# (fixed i and j) run over the contiguous slice X[i, j, :]. Entries are computed for n + p + q <= order.


@numba.njit(cache=True, fastmath=True)
def _axisymmetric_kernel(order, n_start, binom, P, V):
    """Fill P, V of the X family (JO Section 3) started with P_n00 = V_n00 = delta(n, n_start)."""
    size = order + 1
    w_up = np.zeros((size, size))
    w_low = np.zeros((size, size))
    w_v = np.zeros((size, size))
    w_vsum = np.zeros((size, size))
    for n in range(1, size):
        for s in range(1, size):
            b = binom[n + s, n]
            w_up[n, s] = (
                b * n * (2.0 * n + 1.0) * (2.0 * n * s - n - s + 2.0) / (2.0 * (n + 1.0) * (2.0 * s - 1.0) * (n + s))
            )
            w_low[n, s] = b * n * (2.0 * n - 1.0) / (2.0 * (n + 1.0))
            w_v[n, s] = b * n * (4.0 * n * n - 1.0) / (2.0 * (n + 1.0) * (2.0 * s + 1.0))
            w_vsum[n, s] = b
    P[0, n_start, n_start] = 1.0
    V[0, n_start, n_start] = 1.0
    for k in range(1, order + 1):
        for p in range(k + 1):
            q = k - p
            for n in range(1, min(p + 1, order - k) + 1):  # every term needs p - n + 1 >= 0
                i_up = p - n + 1
                total = 0.0
                for s in range(1, q + 1):
                    total += w_up[n, s] * P[i_up, q, s]
                for s in range(1, q - 1):
                    total -= w_v[n, s] * V[i_up, q - 2, s]
                total_v = 0.0
                if p - n - 1 >= 0:
                    for s in range(1, q + 1):
                        lower = P[p - n - 1, q, s]
                        total -= w_low[n, s] * lower
                        total_v += w_vsum[n, s] * lower
                P[q, n + p, n] = total
                V[q, n + p, n] = total - 2.0 * n / ((n + 1.0) * (2.0 * n + 3.0)) * total_v


@numba.njit(cache=True, fastmath=True)
def _pvq_sweep(order, m, w_up, w_low, w_v, w_q, w_qq, w_qp, w_vsum, P, V, Q):
    """The P, V, Q recurrence shared by the Y family (m = 1, JO Eqs. 4.6-4.11) and Z^M (m = 2, J92 Eqs.
    73-76): every index n, s starts at m; the families differ only in their weights and start values."""
    for k in range(1, order + 1):
        for p in range(k + 1):
            q = k - p
            for n in range(m, min(p + 1, order - k) + 1):  # P needs p - n + 1 >= 0, Q needs p - n >= 0
                i_up = p - n + 1
                total_p = 0.0
                for s in range(m, q + 1):
                    total_p += w_up[n, s] * P[i_up, q, s]
                for s in range(m, q - 1):
                    total_p += w_v[n, s] * V[i_up, q - 2, s]
                for s in range(m, q):
                    total_p -= w_q[n, s] * Q[i_up, q - 1, s]
                total_v = 0.0
                total_q = 0.0
                if p - n - 1 >= 0:
                    for s in range(m, q + 1):
                        lower = P[p - n - 1, q, s]
                        total_p += w_low[n, s] * lower
                        total_v += w_vsum[n, s] * lower
                if p - n >= 0:
                    for s in range(m, q):
                        total_q += w_qq[n, s] * Q[p - n, q - 1, s]
                    for s in range(m, q + 1):
                        total_q -= w_qp[n, s] * P[p - n, q, s]
                P[q, n + p, n] = total_p
                V[q, n + p, n] = total_p + 2.0 * n / ((n + 1.0) * (2.0 * n + 3.0)) * total_v
                Q[q, n + p, n] = total_q


@numba.njit(cache=True, fastmath=True)
def _transverse_kernel(order, n_start, p_start, q_start, binom, P, V, Q):
    """Fill P, V, Q of the Y family (JO Eqs. 4.6-4.11); P_n00 = V_n00 = p_start delta(n, n_start),
    Q_n00 = q_start delta(n, 1)."""
    size = order + 1
    w_up = np.zeros((size, size))
    w_low = np.zeros((size, size))
    w_v = np.zeros((size, size))
    w_q = np.zeros((size, size))
    w_qq = np.zeros((size, size))
    w_qp = np.zeros((size, size))
    w_vsum = np.zeros((size, size))
    for n in range(1, size):
        for s in range(1, size):
            b = binom[n + s, n + 1]
            w_up[n, s] = (
                b
                * (2.0 * n + 1.0)
                / (2.0 * (n + 1.0))
                * (3.0 * (n + s) - (n * s + 1.0) * (2.0 * n * s - s - n + 2.0))
                / (s * (n + s) * (2.0 * s - 1.0))
            )
            w_low[n, s] = b * n * (2.0 * n - 1.0) / (2.0 * (n + 1.0))
            w_v[n, s] = b * n * (4.0 * n * n - 1.0) / (2.0 * (n + 1.0) * (2.0 * s + 1.0))
            w_q[n, s] = b * 2.0 * (4.0 * n * n - 1.0) / (3.0 * (n + 1.0))
            w_qq[n, s] = b * s / (n + 1.0)
            w_qp[n, s] = b * 1.5 / (n * s * (n + 1.0))
            w_vsum[n, s] = b
    P[0, n_start, n_start] = p_start
    V[0, n_start, n_start] = p_start
    Q[0, 1, 1] = q_start
    _pvq_sweep(order, 1, w_up, w_low, w_v, w_q, w_qq, w_qp, w_vsum, P, V, Q)


@numba.njit(cache=True, fastmath=True)
def _zm_kernel(order, binom, P, V, Q):
    """Fill P, V, Q of the Z^M family (J92 Eqs. 73-76), started with P_200 = V_200 = 1."""
    size = order + 1
    w_up = np.zeros((size, size))
    w_low = np.zeros((size, size))
    w_v = np.zeros((size, size))
    w_q = np.zeros((size, size))
    w_qq = np.zeros((size, size))
    w_qp = np.zeros((size, size))
    w_vsum = np.zeros((size, size))
    for n in range(2, size):
        for s in range(2, size):
            b = binom[n + s, n + 2]
            w_up[n, s] = (
                b
                * (2.0 * n + 1.0)
                / (n + 1.0)
                * (n * s * (n + s - 2.0 * n * s - 2.0) - 4.0 * (2.0 * n * s - 4.0 * s - 4.0 * n + 2.0))
                / (2.0 * s * (n + s) * (2.0 * s - 1.0))
            )
            w_low[n, s] = b * n * (2.0 * n - 1.0) / (2.0 * (n + 1.0))
            w_v[n, s] = b * n * (2.0 * n + 1.0) * (2.0 * n - 1.0) / (2.0 * (n + 1.0) * (2.0 * s + 1.0))
            w_q[n, s] = b * 2.0 * (2.0 * n + 1.0) * (2.0 * n - 1.0) / (n + 1.0)
            w_qq[n, s] = b * s / (n + 1.0)
            w_qp[n, s] = b * 2.0 / (n * s * (n + 1.0))
            w_vsum[n, s] = b
    P[0, 2, 2] = 1.0
    V[0, 2, 2] = 1.0
    _pvq_sweep(order, 2, w_up, w_low, w_v, w_q, w_qq, w_qp, w_vsum, P, V, Q)


@numba.njit(cache=True)
def _equal_sphere_sums(values, n, k_max):
    """c_k = sum_q X_{n, k-q, q} for k = 0..k_max (the lambda = 1 series coefficient of s^-k)."""
    out = np.zeros(k_max + 1)
    for k in range(k_max + 1):
        acc = 0.0
        for q in range(k + 1):
            acc += values[q, n + k - q, n]
        out[k] = acc
    return out


def series_coefficients(k_max: int) -> dict[str, np.ndarray]:
    """Coefficients c_k (k = 0..k_max) of s^-k in the equal-sphere far-field series.

    Normalised as in JO / J92 for lambda = 1 (f_k(lambda) of JO Eq. 3.15 and its analogues in JO Secs.
    4-7 and J92, Townsend 2023 Eqs. 9, 21, 29; here c_k = f_k(1) / 2^k):
        X11A = sum_even c^XA_k s^-k,       X12A = -sum_odd c^XA_k s^-k,       c^XA_k = sum_q P^XA_{1,k-q,q}
        Y11A = sum_even c^YA_k s^-k,       Y12A = -sum_odd c^YA_k s^-k,       c^YA_k = sum_q P^YA_{1,k-q,q}
        Y11B = 2 sum_odd c^YB_k s^-k,      Y12B = -2 sum_even c^YB_k s^-k,    c^YB_k = sum_q Q^YA_{1,k-q,q}
        Y11C = sum_even c^YC_k s^-k,       Y12C = sum_odd c^YC_k s^-k,        c^YC_k = sum_q Q^YC_{1,k-q,q}
        X11G = 3/4 sum_odd c^XG_k s^-k,    X12G = -3/4 sum_even c^XG_k s^-k,  c^XG_k = sum_q P^XA_{2,k-q,q}
        Y11G = 3/4 sum_odd c^YG_k s^-k,    Y12G = -3/4 sum_even c^YG_k s^-k,  c^YG_k = sum_q P^YA_{2,k-q,q}
        Y11H = -3/8 sum_even c^YH_k s^-k,  Y12H = -3/8 sum_odd c^YH_k s^-k,   c^YH_k = sum_q P^YC_{2,k-q,q}
        X11M = sum_even c^XM_k s^-k,       X12M = sum_odd c^XM_k s^-k,        c^XM_k = sum_q P^XM_{2,k-q,q}
        Y11M, Y12M likewise from P^YM_2;   Z11M = sum_even, Z12M = -sum_odd from P^ZM_2.
    Families: XA (X, n_start 1), XM (X, n_start 2), YA (Y, P = V start at n = 1), YC (Y, Q start at
    n = 1), YM (Y, P = V start at n = 2), ZM.

    X11C, X12C come from :func:`torsion_series_coefficients`.

    Returns a dict from the 22 scalar names to float64 arrays of length k_max + 1
    holding the signed coefficient of s^-k in that scalar (zero for the other parity).
    """
    order = k_max + 2
    shape = (order + 1, order + 1, order + 1)  # dense, ~(k_max + 3)^3 doubles per array, freed per family
    binom = _binomials(2 * order + 2)

    def axisymmetric(n_start, n_out):
        P, V = np.zeros(shape), np.zeros(shape)
        _axisymmetric_kernel(order, n_start, binom, P, V)
        return [_equal_sphere_sums(P, n, k_max) for n in n_out]

    def transverse(n_start, p_start, q_start, p_out, q_out):
        P, V, Q = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        _transverse_kernel(order, n_start, p_start, q_start, binom, P, V, Q)
        return [_equal_sphere_sums(P, n, k_max) for n in p_out] + [_equal_sphere_sums(Q, n, k_max) for n in q_out]

    def zm():
        P, V, Q = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        _zm_kernel(order, binom, P, V, Q)
        return _equal_sphere_sums(P, 2, k_max)

    c_xa, c_xg = axisymmetric(1, (1, 2))
    (c_xm,) = axisymmetric(2, (2,))
    c_ya, c_yg, c_yb = transverse(1, 1.0, 0.0, (1, 2), (1,))
    c_yh, c_yc = transverse(1, 0.0, 1.0, (2,), (1,))
    (c_ym,) = transverse(2, 1.0, 0.0, (2,), ())
    c_zm = zm()

    k = np.arange(k_max + 1)
    even = (k % 2 == 0).astype(float)
    odd = 1.0 - even
    c_x11c, c_x12c = torsion_series_coefficients(k_max)
    return {
        "X11C": c_x11c,
        "X12C": c_x12c,
        "X11A": even * c_xa,
        "X12A": -odd * c_xa,
        "Y11A": even * c_ya,
        "Y12A": -odd * c_ya,
        "Y11B": 2.0 * odd * c_yb,
        "Y12B": -2.0 * even * c_yb,
        "Y11C": even * c_yc,
        "Y12C": odd * c_yc,
        "X11G": 0.75 * odd * c_xg,
        "X12G": -0.75 * even * c_xg,
        "Y11G": 0.75 * odd * c_yg,
        "Y12G": -0.75 * even * c_yg,
        "Y11H": -0.375 * even * c_yh,
        "Y12H": -0.375 * odd * c_yh,
        "X11M": even * c_xm,
        "X12M": odd * c_xm,
        "Y11M": even * c_ym,
        "Y12M": odd * c_ym,
        "Z11M": even * c_zm,
        "Z12M": -odd * c_zm,
    }


def torsion_series_coefficients(k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of s^-k (k = 0..k_max) in X11C and X12C of equal spheres.

    Rotation about the line of centres excites only rotlets, and the image of an axial rotlet L at
    distance d from the centre of a sphere of radius a is the rotlet -(a/d)^3 L at distance a^2/d
    (the exact reflection behind JO Section 6 and Jeffery's 1915 bispherical solution).  Starting from
    the rotlet a^3 Omega at the centre of sphere 1, the k-th image sits at distance d_k from the centre
    of the sphere it was reflected from, d_0 = r, d_k = r - a^2 / d_{k-1}, with strength
    L_k = -(a/d_{k-1})^3 L_{k-1}; even k lie in sphere 1, odd k in sphere 2, so
    X11C = sum_{k even} L_k / (a^3 Omega) and X12C = sum_{k odd} L_k / (a^3 Omega).  With t = a/r the
    e_k = a/d_k obey e_0 = t, e_k = t / (1 - t e_{k-1}); all are power series in t, truncated at t^k_max.

    Returns (c11, c12): float64 arrays of length k_max + 1 (coefficient of s^-k).
    """
    size = k_max + 1

    def multiply(x, y):
        return np.convolve(x, y)[:size]

    def reciprocal(x):
        # 1 / x for a power series with x[0] = 1
        out = np.zeros(size)
        out[0] = 1.0
        for n in range(1, size):
            out[n] = -np.dot(x[1 : n + 1], out[n - 1 :: -1][:n])
        return out

    t = np.zeros(size)
    t[1] = 1.0
    e = t.copy()
    strength = np.zeros(size)
    strength[0] = 1.0
    c11, c12 = strength.copy(), np.zeros(size)
    for k in range(1, size):
        strength = -multiply(strength, multiply(e, multiply(e, e)))
        if not strength.any():
            break
        if k % 2 == 0:
            c11 += strength
        else:
            c12 += strength
        e = multiply(t, reciprocal(np.concatenate(([1.0], -multiply(t, e)[1:]))))
    return c11, c12
