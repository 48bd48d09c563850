"""Compiled eigenvalues of many small real matrices (stability maps).

``np.linalg.eigvals`` on a stack of 5 x 5 matrices spends most of its time in
per-matrix LAPACK overhead (about 1.3e5 matrices/s on two cores). Maps need
the eigenvalues of ~1e6 small closed-loop matrices per second, so this module
runs the classic eigenvalue-only path of EISPACK ``rg`` on each matrix, compiled
with numba and parallel over the stack:

1. ``balanc``: Parlett-Reinsch diagonal balancing by powers of 2 (exact, no
   rounding), which equalises row and column norms. The loop matrices mix
   ``1/T_s`` and ``T_s**2 / M_r`` entries, so this matters.
2. ``elmhes``: reduction to upper Hessenberg form by stabilised elementary
   similarity transformations (Gaussian elimination with partial pivoting).
3. ``hqr``: the Francis double-shift QR iteration on the Hessenberg matrix,
   with deflation when a subdiagonal entry is negligible against its
   neighbours and the exceptional shifts of EISPACK after 10 and 20 iterations.

References: Wilkinson and Reinsch, *Handbook for Automatic Computation II*
(1971), contributions II/11 (balance), II/13 (elmhes) and II/14 (hqr); the
same algorithms as in Press et al., *Numerical Recipes*, 2nd ed., section 11.5-11.6.

The results agree with ``np.linalg.eigvals`` (LAPACK ``dgeev``: balancing,
Householder Hessenberg, QR) to rounding: both are backward stable, so each
computed eigenvalue is exact for a matrix within ``O(n eps ||A||)`` of the
input. A matrix on which the iteration does not converge (never seen in the
tests) is reported with ``ok = False`` and the caller falls back to LAPACK.

Also here, for the same maps: the stable flag without eigenvalues (a Routh
array in the delta operator, :func:`circle_flags`) and the exact ZOH of a
2-state plant in closed form (:func:`zoh2`).

All functions are pure numerics and accept any leading batch shape.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from compliant._aot import compiled
from compliant.models.plant import SPLIT_CHUNK, run_split

#: Unit roundoff of IEEE double precision (deflation test of ``hqr``).
_EPS = 2.220446049250313e-16

#: QR iterations allowed per eigenvalue before giving up (EISPACK allows 30).
_MAX_ITS = 60


@nb.njit(cache=True, inline="always")
def _sign(a, b):
    return abs(a) if b >= 0.0 else -abs(a)


@nb.njit(cache=True)
def _balance(a, n):
    """Parlett-Reinsch balancing of ``a[1:n+1, 1:n+1]`` in place (radix 2)."""
    radix = 2.0
    sqrdx = radix * radix
    done = False
    while not done:
        done = True
        for i in range(1, n + 1):
            r = 0.0
            c = 0.0
            for j in range(1, n + 1):
                if j != i:
                    c += abs(a[j, i])
                    r += abs(a[i, j])
            if c != 0.0 and r != 0.0:
                g = r / radix
                f = 1.0
                s = c + r
                while c < g:
                    f *= radix
                    c *= sqrdx
                g = r * radix
                while c > g:
                    f /= radix
                    c /= sqrdx
                if (c + r) / f < 0.95 * s:
                    done = False
                    g = 1.0 / f
                    for j in range(1, n + 1):
                        a[i, j] *= g
                    for j in range(1, n + 1):
                        a[j, i] *= f


@nb.njit(cache=True)
def _hessenberg(a, n):
    """Reduce ``a[1:n+1, 1:n+1]`` to upper Hessenberg form (``elmhes``) in place."""
    for m in range(2, n):
        x = 0.0
        i = m
        for j in range(m, n + 1):
            if abs(a[j, m - 1]) > abs(x):
                x = a[j, m - 1]
                i = j
        if i != m:
            for j in range(m - 1, n + 1):
                t = a[i, j]
                a[i, j] = a[m, j]
                a[m, j] = t
            for j in range(1, n + 1):
                t = a[j, i]
                a[j, i] = a[j, m]
                a[j, m] = t
        if x != 0.0:
            for i2 in range(m + 1, n + 1):
                y = a[i2, m - 1]
                if y != 0.0:
                    y /= x
                    a[i2, m - 1] = y
                    for j in range(m, n + 1):
                        a[i2, j] -= y * a[m, j]
                    for j in range(1, n + 1):
                        a[j, m] += y * a[j, i2]
    # The multipliers left below the subdiagonal are not part of the result.
    for i in range(3, n + 1):
        for j in range(1, i - 1):
            a[i, j] = 0.0


@nb.njit(cache=True)
def _hqr(a, n, wr, wi):
    """Eigenvalues of the upper Hessenberg ``a[1:n+1, 1:n+1]`` (destroyed).

    Fills ``wr[1:n+1]``, ``wi[1:n+1]``; returns False if an eigenvalue needed
    more than :data:`_MAX_ITS` iterations.
    """
    anorm = 0.0
    for i in range(1, n + 1):
        for j in range(max(i - 1, 1), n + 1):
            anorm += abs(a[i, j])
    nn = n
    t = 0.0
    p = q = r = s = w = x = y = z = 0.0
    while nn >= 1:
        its = 0
        while True:
            l = 1
            for ll in range(nn, 1, -1):
                s = abs(a[ll - 1, ll - 1]) + abs(a[ll, ll])
                if s == 0.0:
                    s = anorm
                if abs(a[ll, ll - 1]) <= _EPS * s:
                    a[ll, ll - 1] = 0.0
                    l = ll
                    break
            x = a[nn, nn]
            if l == nn:
                wr[nn] = x + t
                wi[nn] = 0.0
                nn -= 1
                break
            y = a[nn - 1, nn - 1]
            w = a[nn, nn - 1] * a[nn - 1, nn]
            if l == nn - 1:
                p = 0.5 * (y - x)
                q = p * p + w
                z = math.sqrt(abs(q))
                x += t
                if q >= 0.0:
                    z = p + _sign(z, p)
                    wr[nn - 1] = x + z
                    wr[nn] = x + z
                    if z != 0.0:
                        wr[nn] = x - w / z
                    wi[nn - 1] = 0.0
                    wi[nn] = 0.0
                else:
                    wr[nn - 1] = x + p
                    wr[nn] = x + p
                    wi[nn - 1] = -z
                    wi[nn] = z
                nn -= 2
                break
            if its >= _MAX_ITS:
                return False
            if its > 0 and its % 10 == 0:
                # Exceptional shift (EISPACK hqr).
                t += x
                for i in range(1, nn + 1):
                    a[i, i] -= x
                s = abs(a[nn, nn - 1]) + abs(a[nn - 1, nn - 2])
                x = 0.75 * s
                y = x
                w = -0.4375 * s * s
            its += 1
            m = nn - 2
            while m >= l:
                z = a[m, m]
                r = x - z
                s = y - z
                p = (r * s - w) / a[m + 1, m] + a[m, m + 1]
                q = a[m + 1, m + 1] - z - r - s
                r = a[m + 2, m + 1]
                s = 1.0 / (abs(p) + abs(q) + abs(r))
                p *= s
                q *= s
                r *= s
                if m == l:
                    break
                u = abs(a[m, m - 1]) * (abs(q) + abs(r))
                v = abs(p) * (abs(a[m - 1, m - 1]) + abs(z) + abs(a[m + 1, m + 1]))
                if u <= _EPS * v:
                    break
                m -= 1
            for i in range(m + 2, nn + 1):
                a[i, i - 2] = 0.0
                if i != m + 2:
                    a[i, i - 3] = 0.0
            for k in range(m, nn):
                if k != m:
                    p = a[k, k - 1]
                    q = a[k + 1, k - 1]
                    r = 0.0
                    if k != nn - 1:
                        r = a[k + 2, k - 1]
                    x = abs(p) + abs(q) + abs(r)
                    if x != 0.0:
                        xi = 1.0 / x
                        p *= xi
                        q *= xi
                        r *= xi
                s = _sign(math.sqrt(p * p + q * q + r * r), p)
                if s != 0.0:
                    if k == m:
                        if l != m:
                            a[k, k - 1] = -a[k, k - 1]
                    else:
                        a[k, k - 1] = -s * x
                    p += s
                    si = 1.0 / s
                    x = p * si
                    y = q * si
                    z = r * si
                    pi = 1.0 / p
                    q *= pi
                    r *= pi
                    mmin = nn if nn < k + 3 else k + 3
                    if k != nn - 1:
                        for j in range(k, nn + 1):
                            p = a[k, j] + q * a[k + 1, j] + r * a[k + 2, j]
                            a[k + 2, j] -= p * z
                            a[k + 1, j] -= p * y
                            a[k, j] -= p * x
                        for i in range(l, mmin + 1):
                            p = x * a[i, k] + y * a[i, k + 1] + z * a[i, k + 2]
                            a[i, k + 2] -= p * r
                            a[i, k + 1] -= p * q
                            a[i, k] -= p
                    else:
                        for j in range(k, nn + 1):
                            p = a[k, j] + q * a[k + 1, j]
                            a[k + 1, j] -= p * y
                            a[k, j] -= p * x
                        for i in range(l, mmin + 1):
                            p = x * a[i, k] + y * a[i, k + 1]
                            a[i, k + 1] -= p * q
                            a[i, k] -= p
    return True


@nb.njit(cache=True)
def _eig_one(A, work, wr, wi):
    """Eigenvalues of ``A`` (n x n) into ``wr[1:], wi[1:]``; False if not computed."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            v = A[i, j]
            if not math.isfinite(v):
                return False
            work[i + 1, j + 1] = v
    if n == 0:
        return True
    _balance(work, n)
    _hessenberg(work, n)
    return _hqr(work, n, wr, wi)


@nb.njit(cache=True, nogil=True)
def _eig_range(A, wr_out, wi_out, ok, start, stop):
    n = A.shape[1]
    work = np.zeros((n + 1, n + 1))
    wr = np.zeros(n + 1)
    wi = np.zeros(n + 1)
    for b in range(start, stop):
        good = _eig_one(A[b], work, wr, wi)
        ok[b] = good
        for i in range(n):
            wr_out[b, i] = wr[i + 1] if good else np.nan
            wi_out[b, i] = wi[i + 1] if good else np.nan


@nb.njit(cache=True, inline="always")
def extremes(wr, wi, n):
    """``(max |lambda|, max Re lambda)`` of ``wr[1:n+1] + j wi[1:n+1]``."""
    r2 = 0.0
    alpha = -np.inf
    big = False
    for i in range(1, n + 1):
        a = wr[i]
        b = wi[i]
        if abs(a) > 1e150 or abs(b) > 1e150:
            big = True
        m = a * a + b * b
        if m > r2:
            r2 = m
        if a > alpha:
            alpha = a
    if not big:
        return math.sqrt(r2), alpha
    rho = 0.0
    for i in range(1, n + 1):
        rho = max(rho, math.hypot(wr[i], wi[i]))
    return rho, alpha


@nb.njit(cache=True, nogil=True)
def _extremes_range(A, radius, abscissa, ok, start, stop):
    """Spectral radius and largest real part of each matrix in ``[start, stop)``."""
    n = A.shape[1]
    work = np.zeros((n + 1, n + 1))
    wr = np.zeros(n + 1)
    wi = np.zeros(n + 1)
    for b in range(start, stop):
        good = _eig_one(A[b], work, wr, wi)
        ok[b] = good
        rho, alpha = extremes(wr, wi, n)
        radius[b] = rho if good else np.nan
        abscissa[b] = alpha if good else np.nan


# ------------------------------------------------- stability without eigenvalues
#
# Whether every eigenvalue of a sampled loop's matrix ``A`` lies inside the
# circle ``|z| < r`` needs no eigenvalues. In the delta operator
# ``delta = (z - 1) / T`` (Middleton and Goodwin, *Digital Control and
# Estimation: A Unified Approach*, 1990, ch. 2) the eigenvalues of
# ``A_delta = (A - I) / T`` are those of ``A`` moved to where they cluster no
# more: as ``T -> 0`` they tend to the continuous loop's, whereas the
# coefficients of ``det(z I - A)`` then describe roots crowded at ``z = 1``
# (perturbing them by rounding moves such roots by ``eps**(1/m)``). The
# characteristic polynomial of ``A_delta`` comes from its Hessenberg form
# (La Budde's recurrence, Wilkinson, *The Algebraic Eigenvalue Problem*, 1965,
# sec. 6.57; Rehman and Ipsen, 2011); the circle ``|z| < r`` becomes a left
# half-plane under the bilinear map ``s = 2 delta' / (2 + T delta')`` of the
# radius-scaled ``delta' = (z / r - 1) / T`` (``s`` tends to ``delta`` as
# ``T -> 0``), and there the Routh array counts the roots on the wrong side
# (Routh 1877; the Schur-Cohn-Jury test of the circle, carried to the half
# plane). Its cost is a Hessenberg reduction and ``O(n^2)`` more, against the
# ``~10 n^3`` of the QR iteration.

#: A Routh entry smaller than this many roundings of the products it came from
#: counts as zero: the test is then inconclusive (the caller uses eigenvalues).
_ROUTH_GUARD = 1e3


@nb.njit(cache=True)
def _delta_charpoly(A, T, work, P, c):
    """Coefficients ``c[k]`` (of ``delta**k``) of ``det(delta I - (A - I) / T)``.

    ``work`` is an ``(n + 1, n + 1)`` scratch, ``P`` an ``(n + 1, n + 1)`` one;
    returns False where ``A`` has a non-finite entry.
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            v = A[i, j]
            if not math.isfinite(v):
                return False
            work[i + 1, j + 1] = ((v - 1.0) if i == j else v) / T
    # No balancing: the coefficients do not change under a diagonal similarity,
    # and the reduction's pivoting copes with the loops' scaling (the flags are
    # tested under random diagonal similarities of 1e+-9); balancing cost more
    # than the rest of the test.
    _hessenberg(work, n)
    # La Budde: p_k = (x - h_kk) p_{k-1} - sum_{i<k} h_ik (h_{k,k-1} ... h_{i+1,i}) p_{i-1}.
    for k in range(n + 1):
        for j in range(n + 1):
            P[k, j] = 0.0
    P[0, 0] = 1.0
    for k in range(1, n + 1):
        h = work[k, k]
        for j in range(k + 1):
            up = P[k - 1, j - 1] if j >= 1 else 0.0
            P[k, j] = up - h * P[k - 1, j]
        beta = 1.0
        for i in range(k - 1, 0, -1):
            beta *= work[i + 1, i]
            f = work[i, k] * beta
            if f != 0.0:
                for j in range(i):
                    P[k, j] -= f * P[i - 1, j]
    for j in range(n + 1):
        c[j] = P[n, j]
    return True


@nb.njit(cache=True)
def _inside(c, n, T, r, d, R, row0, row1):
    """Whether every root ``z = 1 + T delta`` of ``sum c[k] delta**k`` has ``|z| < r``.

    Returns 1 (all inside), 0 (one or more on or outside the circle) or -1
    (inconclusive: a Routh entry lost in rounding, or a root at ``z = -r``).
    ``d``, ``R`` have ``n + 1`` entries, ``row0``, ``row1`` ``n // 2 + 2``.
    """
    # delta = a + r delta' with a = (r - 1) / T: Taylor shift by a, then scale.
    a = (r - 1.0) / T
    for k in range(n + 1):
        d[k] = c[k]
    if a != 0.0:
        for i in range(n):
            for j in range(n - 1, i - 1, -1):
                d[j] += a * d[j + 1]
    sc = 1.0
    for k in range(n + 1):
        d[k] *= sc
        sc *= r
    # R(s) = (2 - T s)**n q(2 s / (2 - T s)), by R <- R (2 - T s) + d_k (2 s)**k.
    for k in range(n + 1):
        R[k] = 0.0
    R[0] = d[0]
    deg = 0
    p2 = 1.0
    for k in range(1, n + 1):
        for j in range(deg + 1, 0, -1):
            R[j] = 2.0 * R[j] - T * R[j - 1]
        R[0] = 2.0 * R[0]
        deg += 1
        p2 *= 2.0
        R[k] += d[k] * p2
    lead = R[n]
    if not math.isfinite(lead) or lead == 0.0:
        return -1
    sgn = 1.0 if lead > 0.0 else -1.0
    # Routh array: rows 0 and 1 from the descending coefficients; every first
    # entry must be positive. An entry below the rounding of the two products it
    # is the difference of is undecided.
    m = n // 2 + 1
    for j in range(m + 1):
        row0[j] = 0.0
        row1[j] = 0.0
    for j in range(m):
        if n - 2 * j >= 0:
            row0[j] = sgn * R[n - 2 * j]
        if n - 1 - 2 * j >= 0:
            row1[j] = sgn * R[n - 1 - 2 * j]
    if n >= 1 and not row1[0] > 0.0:
        return 0 if math.isfinite(row1[0]) else -1
    for _ in range(n - 1):
        p = row1[0]
        f = row0[0] / p
        first = row0[1] - f * row1[1]
        bound = _ROUTH_GUARD * _EPS * (abs(row0[1]) + abs(f * row1[1]))
        for j in range(m):
            new = row0[j + 1] - f * row1[j + 1]
            row0[j] = row1[j]
            row1[j] = new
        if not math.isfinite(first) or abs(first) <= bound:
            return -1
        if first < 0.0:
            return 0
    return 1


@nb.njit(cache=True, inline="always")
def _circle_flag(c, n, T, boundary, band, hint, d, R, row0, row1):
    """1: every ``|z| < boundary - band``; 0: one ``|z| >= boundary + band``; -1: neither known.

    ``hint`` (the likely answer, e.g. a neighbouring grid point's) picks which
    circle is tried first, so that a guess that holds costs one Routh array.
    """
    if hint == 0:
        hi = _inside(c, n, T, boundary + band, d, R, row0, row1)
        if hi == 0:
            return 0
        lo = _inside(c, n, T, boundary - band, d, R, row0, row1)
        return 1 if lo == 1 else -1
    lo = _inside(c, n, T, boundary - band, d, R, row0, row1)
    if lo == 1:
        return 1
    hi = _inside(c, n, T, boundary + band, d, R, row0, row1)
    return 0 if hi == 0 else -1


@nb.njit(cache=True, nogil=True)
def _circle_range(A, T, boundary, band, flag, start, stop):
    """:func:`_circle_flag` of each matrix in ``[start, stop)`` (sample time ``T[b]``)."""
    n = A.shape[1]
    work = np.zeros((n + 1, n + 1))
    P = np.zeros((n + 1, n + 1))
    c = np.zeros(n + 1)
    d = np.zeros(n + 1)
    R = np.zeros(n + 1)
    row0 = np.zeros(n // 2 + 2)
    row1 = np.zeros(n // 2 + 2)
    for b in range(start, stop):
        if not _delta_charpoly(A[b], T[b], work, P, c):
            flag[b] = -1
        else:
            flag[b] = _circle_flag(c, n, T[b], boundary, band, 1, d, R, row0, row1)


def circle_flags(
    A: np.ndarray, sample_time: np.ndarray | float, boundary: float, band: float
) -> np.ndarray:
    """Whether each matrix's eigenvalues lie inside ``|z| < boundary``, without eigenvalues.

    The delta-operator Routh test of the module's section "stability without
    eigenvalues", run at the radii ``boundary - band`` and ``boundary + band``.

    Parameters
    ----------
    A : array_like, shape ``S + (n, n)``
        Real one-sample maps of sampled loops.
    sample_time : float or array_like broadcastable to ``S``
        ``T`` of the delta operator, s (> 0; any positive value gives the same
        flag in exact arithmetic, the sample time gives well-scaled coefficients).
    boundary : float
        Radius of the circle (1 for plain stability).
    band : float
        Half-width of the band around the circle where no verdict is given
        (``0 < band < boundary``).

    Returns
    -------
    ndarray of int8, shape ``S``
        1 where the spectral radius is below ``boundary - band``, 0 where it is
        at least ``boundary + band``, -1 in the band or where the test could not
        decide (non-finite entries, rounding): use eigenvalues there.
    """
    flat, batch = _stack(A)
    N = flat.shape[0]
    T = np.ascontiguousarray(np.broadcast_to(np.asarray(sample_time, float), batch).ravel())
    flag = np.empty(N, np.int8)
    if N:
        run_split(N, lambda a, b: _circle_range(flat, T, boundary, band, flag, a, b))
    return flag.reshape(batch)


# ------------------------------------------------ exact ZOH of a 2-state plant
#
# A real 2 x 2 matrix is ``A = sigma I + N`` with ``sigma = tr(A) / 2`` and a
# trace-free ``N``, for which ``N^2 = q I``, ``q = sigma^2 - det(A)``
# (Cayley-Hamilton). Every analytic function of ``A`` is then ``x I + y N``
# with two scalars, and products stay in that form:
# ``(x1 I + y1 N)(x2 I + y2 N) = (x1 x2 + q y1 y2) I + (x1 y2 + x2 y1) N``.
# The ZOH ``Phi = e^{A T}``, ``Gamma = F B`` with ``F = int_0^T e^{A t} dt``
# is computed in that algebra. Where the eigenvalues ``sigma +- sqrt(q)`` are
# at least ``1/T`` apart (``|q| T^2 >= 1/4``), from them: real ones with
# ``expm1`` and ``(e^z - 1)/z`` (the smaller from ``det = lambda_1 lambda_2``,
# free of cancellation), a complex pair ``sigma +- j w`` with ``cos`` and
# ``sin``. Closer together (the divided differences would cancel), by scaling
# and squaring (Moler and Van Loan, "Nineteen dubious ways...", SIAM Review
# 45(1), 2003, method 3): the Taylor series of ``E = Phi - I`` and ``F`` at
# ``h = T / 2^s`` with ``(|sigma| + sqrt|q|) h <= 1/2`` (both eigenvalues are
# within that bound, and the scalars depend on ``sigma, q`` only, so the
# truncation error is below ``0.5^16 / 16!`` of the leading term whatever the
# non-normality of ``N``), then ``s`` doublings ``F(2h) = (2 I + E) F``,
# ``E(2h) = 2 E + E^2``. ``E`` is carried instead of ``Phi`` while it is small,
# so that ``(Phi - I) / T``, what the delta-operator test reads, keeps its
# relative accuracy as ``T -> 0``; once ``|E| > 1/4`` the doublings square
# ``Phi`` itself. Normwise as accurate as ``scipy.linalg.expm`` (tests), in
# about a quarter of the general exponential's time (0.14-0.16 against
# 0.53-0.55 us per point, one thread, a map's plants).

_ZOH2_TERMS = 16


@nb.njit(cache=True, inline="always")
def _phi1(z):
    """``(e^z - 1) / z`` of a real ``z`` (1 at 0)."""
    return math.expm1(z) / z if z != 0.0 else 1.0


@nb.njit(cache=True, inline="always")
def _zoh2_scalars(sigma, q, det, T):
    """``(ex, ey, fx, fy)``: ``e^{AT} - I = ex I + ey N`` and ``F = fx I + fy N``."""
    rho = abs(sigma) + math.sqrt(abs(q))
    if not math.isfinite(rho * T):
        return np.nan, np.nan, np.nan, np.nan
    u = q * T * T
    if u >= 0.25:
        # Real eigenvalues at least 1/T apart: lambda = sigma -+ sqrt(q), the one
        # of smaller magnitude from det = lambda_1 lambda_2 (no cancellation).
        r = math.sqrt(q)
        big = sigma - r if sigma < 0.0 else sigma + r
        small = det / big
        e1 = math.expm1(big * T)
        e2 = math.expm1(small * T)
        p1 = T * _phi1(big * T)
        p2 = T * _phi1(small * T)
        sgn = -1.0 if sigma < 0.0 else 1.0  # big = sigma + sgn r
        ex = 0.5 * (e1 + e2)
        ey = sgn * (e1 - e2) / (2.0 * r)
        return ex, ey, 0.5 * (p1 + p2), sgn * (p1 - p2) / (2.0 * r)
    if u <= -0.25:
        # Complex pair sigma +- j w, w T >= 1/2: e^{AT} = e^{sigma T} (cos wT I + sin wT / w N).
        w = math.sqrt(-q)
        g = math.exp(sigma * T)
        c = math.cos(w * T)
        sn = math.sin(w * T)
        ex = math.expm1(sigma * T) * c - 2.0 * math.sin(0.5 * w * T) ** 2  # g c - 1
        ey = g * sn / w
        # F = int_0^T e^{A t} dt: fx + j w fy = (e^{lambda T} - 1) / lambda, lambda = sigma + j w.
        den = sigma * sigma + w * w
        fx = (ex * sigma + g * sn * w) / den
        fy = (g * sn * sigma - ex * w) / (den * w)
        return ex, ey, fx, fy
    # |q| T^2 < 1/4: nearly equal eigenvalues. Taylor series of E and F at
    # h = T / 2^s with (|sigma| + sqrt|q|) h <= 1/2, then s doublings.
    s = 0
    if rho * T > 0.5:
        s = int(math.ceil(math.log2(rho * T / 0.5)))
        while rho * math.ldexp(T, -s) > 0.5:
            s += 1
    h = math.ldexp(T, -s)
    tx, ty = 1.0, 0.0  # term_k = (A h)^k / k!  as  tx I + ty N
    ex, ey = 0.0, 0.0
    fx, fy = h, 0.0  # F = h sum term_k / (k + 1)
    sh = sigma * h
    for k in range(1, _ZOH2_TERMS + 1):
        nx = (tx * sh + ty * q * h) / k
        ny = (tx * h + ty * sh) / k
        tx, ty = nx, ny
        ex += tx
        ey += ty
        fx += h * tx / (k + 1)
        fy += h * ty / (k + 1)
    small_e = True
    for _ in range(s):
        if small_e and abs(ex) + math.sqrt(abs(q)) * abs(ey) > 0.25:
            small_e = False
            ex += 1.0  # from here on (ex, ey) is Phi itself
        if small_e:
            # F <- (2 I + E) F,  E <- 2 E + E^2
            nfx = 2.0 * fx + ex * fx + q * ey * fy
            nfy = 2.0 * fy + ex * fy + ey * fx
            nex = 2.0 * ex + ex * ex + q * ey * ey
            ney = 2.0 * ey + 2.0 * ex * ey
        else:
            # F <- (I + Phi) F,  Phi <- Phi^2
            nfx = fx + ex * fx + q * ey * fy
            nfy = fy + ex * fy + ey * fx
            nex = ex * ex + q * ey * ey
            ney = 2.0 * ex * ey
        fx, fy, ex, ey = nfx, nfy, nex, ney
    if not small_e:
        ex -= 1.0
    return ex, ey, fx, fy


@nb.njit(cache=True, nogil=True)
def _zoh2_range(A, B, T, Phi, G, start, stop):
    """``Phi[b], G[b]``: the exact ZOH of ``x' = A[b] x + B[b] u`` over ``T[b]``, 2 states."""
    m = B.shape[2]
    for b in range(start, stop):
        a11 = A[b, 0, 0]
        a12 = A[b, 0, 1]
        a21 = A[b, 1, 0]
        a22 = A[b, 1, 1]
        sigma = 0.5 * (a11 + a22)
        n11 = a11 - sigma
        q = n11 * n11 + a12 * a21
        det = a11 * a22 - a12 * a21
        ex, ey, fx, fy = _zoh2_scalars(sigma, q, det, T[b])
        Phi[b, 0, 0] = 1.0 + ex + ey * n11
        Phi[b, 0, 1] = ey * a12
        Phi[b, 1, 0] = ey * a21
        Phi[b, 1, 1] = 1.0 + ex - ey * n11
        f11 = fx + fy * n11
        f12 = fy * a12
        f21 = fy * a21
        f22 = fx - fy * n11
        for j in range(m):
            b1 = B[b, 0, j]
            b2 = B[b, 1, j]
            G[b, 0, j] = f11 * b1 + f12 * b2
            G[b, 1, j] = f21 * b1 + f22 * b2


def zoh2(
    A: np.ndarray, B: np.ndarray, sample_time: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH ``(Phi, Gamma)`` of ``x' = A x + B u`` for 2-state systems, batched.

    The same quantities as :func:`compliant.models.plant.zoh_discretize`
    (``Phi = e^{A T}``, ``Gamma = int_0^T e^{A t} dt B``), from the two-scalar
    algebra of 2 x 2 matrices (see the section above), in about a quarter of
    the time.

    Parameters
    ----------
    A : array_like, shape ``S_A + (2, 2)``
        Real continuous system matrices, 1/s.
    B : array_like, shape ``S_B + (2, m)``
        Input matrices.
    sample_time : float or array_like, shape ``S_T``
        ``T > 0``, s.

    Returns
    -------
    Phi : ndarray, shape ``S + (2, 2)``
    Gamma : ndarray, shape ``S + (2, m)``
        ``S`` is the broadcast of ``S_A``, ``S_B`` and ``S_T``; non-finite
        where the exponential overflows.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    T = np.asarray(sample_time, float)
    if A.shape[-2:] != (2, 2) or B.shape[-2] != 2:
        raise ValueError(f"zoh2 needs 2 x 2 systems, got A {A.shape} and B {B.shape}")
    S = np.broadcast_shapes(A.shape[:-2], B.shape[:-2], T.shape)
    m = B.shape[-1]
    N = int(np.prod(S)) if S else 1
    fa = np.ascontiguousarray(np.broadcast_to(A, S + (2, 2)).reshape(N, 2, 2))
    fb = np.ascontiguousarray(np.broadcast_to(B, S + (2, m)).reshape(N, 2, m))
    ft = np.ascontiguousarray(np.broadcast_to(T, S).reshape(N))
    Phi = np.empty((N, 2, 2))
    G = np.empty((N, 2, m))
    args = (fa, fb, ft, Phi, G)
    aot = compiled("zoh2_range", (*args, 0, N)) if N < 2 * SPLIT_CHUNK else None
    if aot is not None:
        aot(*args, 0, N)
    elif N:
        run_split(N, lambda a, b: _zoh2_range(*args, a, b))
    return Phi.reshape(S + (2, 2)), G.reshape(S + (2, m))


def _stack(A: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    A = np.asarray(A, float)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"need a stack of square matrices, got shape {A.shape}")
    batch = A.shape[:-2]
    return np.ascontiguousarray(A.reshape((-1,) + A.shape[-2:])), batch


def eigvals(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of every matrix of a stack, like ``np.linalg.eigvals``.

    Parameters
    ----------
    A : array_like, shape ``S + (n, n)``
        Real matrices.

    Returns
    -------
    ndarray of complex, shape ``S + (n,)``
        Unordered eigenvalues; NaN for a matrix with non-finite entries.
    """
    flat, batch = _stack(A)
    N, n = flat.shape[0], flat.shape[-1]
    wr = np.empty((N, n))
    wi = np.empty((N, n))
    ok = np.empty(N, np.bool_)
    if N:
        run_split(N, lambda a, b: _eig_range(flat, wr, wi, ok, a, b))
    out = wr + 1j * wi
    _fallback(flat, ok, lambda M: np.linalg.eigvals(M), out)
    return out.reshape(batch + (n,))


def spectral_extremes(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spectral radius ``max |lambda|`` and spectral abscissa ``max Re lambda``.

    Parameters
    ----------
    A : array_like, shape ``S + (n, n)``
        Real matrices (``n = 0`` gives radius 0 and abscissa ``-inf``).

    Returns
    -------
    radius, abscissa : ndarray, shape ``S``
        NaN where the matrix has non-finite entries.
    """
    flat, batch = _stack(A)
    N = flat.shape[0]
    radius = np.empty(N)
    abscissa = np.empty(N)
    ok = np.empty(N, np.bool_)
    if N:
        run_split(N, lambda a, b: _extremes_range(flat, radius, abscissa, ok, a, b))
    if not ok.all():
        bad = np.nonzero(~ok)[0]
        finite = np.isfinite(flat[bad]).all(axis=(-2, -1))
        for b in bad[finite]:
            ev = np.linalg.eigvals(flat[b])
            radius[b] = np.max(np.abs(ev))
            abscissa[b] = np.max(ev.real)
    return radius.reshape(batch), abscissa.reshape(batch)


def _fallback(flat: np.ndarray, ok: np.ndarray, fn, out: np.ndarray) -> None:
    """LAPACK for the (finite) matrices the compiled iteration did not finish."""
    if ok.all():
        return
    bad = np.nonzero(~ok)[0]
    finite = np.isfinite(flat[bad]).all(axis=(-2, -1))
    for b in bad[finite]:
        out[b] = fn(flat[b])
