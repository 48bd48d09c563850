"""The compiled per-point pass of the stability maps: assemble each loop, judge it.

Imports nothing but numba, numpy and :mod:`compliant.analysis.fastlinalg`, so
that the package's ahead-of-time build (:mod:`compliant._aot`) can compile it
without the rest of the library.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from compliant.analysis.fastlinalg import (
    _circle_flag,
    _delta_charpoly,
    _eig_one,
    extremes,
)


@nb.njit(cache=True)
def _controller_products(C, D, E, ED, Wq):
    """``ED = E D`` and ``Wq = E C``: the controller's part of the command row."""
    n_w = E.shape[0]
    n_y = C.shape[0]
    n_q = C.shape[1]
    for i in range(n_w):
        for j in range(6):
            acc = 0.0
            for k in range(n_y):
                acc += E[i, k] * D[k, j]
            ED[i, j] = acc
        for j in range(n_q):
            acc = 0.0
            for k in range(n_y):
                acc += E[i, k] * C[k, j]
            Wq[i, j] = acc


@nb.njit(cache=True)
def _assemble_with(Acl, Phi, Gw, Mp, A, B, d, ED, Wp, Wq):
    """``Acl`` of one phase from the controller products of :func:`_controller_products`."""
    n_p = Phi.shape[0]
    n_w = Gw.shape[1]
    n_q = A.shape[0]
    n = Acl.shape[0]
    for i in range(n):
        for j in range(n):
            Acl[i, j] = 0.0
    for i in range(n_w):
        for j in range(n_p):
            acc = 0.0
            for k in range(6):
                acc += ED[i, k] * Mp[k, j]
            Wp[i, j] = acc
    for i in range(n_q):
        for j in range(n_p):
            acc = 0.0
            for k in range(6):
                acc += B[i, k] * Mp[k, j]
            Acl[n_p + i, j] = acc
        for j in range(n_q):
            Acl[n_p + i, n_p + j] = A[i, j]
    if d == 0:
        for i in range(n_p):
            for j in range(n_p):
                acc = Phi[i, j]
                for k in range(n_w):
                    acc += Gw[i, k] * Wp[k, j]
                Acl[i, j] = acc
            for j in range(n_q):
                acc = 0.0
                for k in range(n_w):
                    acc += Gw[i, k] * Wq[k, j]
                Acl[i, n_p + j] = acc
        return
    r0 = n_p + n_q
    for i in range(n_p):
        for j in range(n_p):
            Acl[i, j] = Phi[i, j]
        for k in range(n_w):
            Acl[i, r0 + (d - 1) * n_w + k] = Gw[i, k]
    for i in range(n_w):
        for j in range(n_p):
            Acl[r0 + i, j] = Wp[i, j]
        for j in range(n_q):
            Acl[r0 + i, n_p + j] = Wq[i, j]
    for s in range(1, d):
        for k in range(n_w):
            Acl[r0 + s * n_w + k, r0 + (s - 1) * n_w + k] = 1.0


@nb.njit(cache=True)
def _assemble_into(Acl, Phi, Gw, Mp, A, B, C, D, E, d, ED, Wp, Wq):
    """``Acl`` of one phase, exactly as ``loops._assemble`` builds it."""
    _controller_products(C, D, E, ED, Wq)
    _assemble_with(Acl, Phi, Gw, Mp, A, B, d, ED, Wp, Wq)


@nb.njit(cache=True, nogil=True)
def _loop_extremes(
    Phi,
    Gw,
    ip,
    Mp,
    im,
    Ac,
    Bc,
    Cc,
    Dc,
    Ec,
    ic,
    d,
    schedule,
    periodic,
    T,
    boundary,
    band,
    radius,
    abscissa,
    flag,
    ok,
    start,
    stop,
):
    """Assemble each point's loop (or its monodromy) and judge it.

    With ``band > 0`` (one-sample maps only) each point first gets the
    eigenvalue-free flag of :func:`compliant.analysis.fastlinalg._circle_flag`
    against the circle ``|z| < boundary`` (sample time ``T[b]``); only a point it
    leaves undecided (``flag = -1``) gets its eigenvalues, and the others have
    radius and abscissa NaN. With ``band = 0`` every point gets its eigenvalues
    and ``flag = -1``.
    """
    n_p = Phi.shape[1]
    n_w = Gw.shape[2]
    n_q = Ac.shape[2]
    P = Ac.shape[1]
    n = n_p + n_q + d * n_w
    maps = np.zeros((P, n, n))
    M = np.zeros((n, n))
    tmp = np.zeros((n, n))
    work = np.zeros((n + 1, n + 1))
    wr = np.zeros(n + 1)
    wi = np.zeros(n + 1)
    P2 = np.zeros((n + 1, n + 1))
    cp = np.zeros(n + 1)
    d1 = np.zeros(n + 1)
    R1 = np.zeros(n + 1)
    row0 = np.zeros(n // 2 + 2)
    row1 = np.zeros(n // 2 + 2)
    fast = band > 0.0 and not periodic
    ED = np.zeros((n_w, 6))
    Wp = np.zeros((n_w, n_p))
    Wq = np.zeros((n_w, n_q))
    last_c = -1
    hint = 1
    for b in range(start, stop):
        p = ip[b]
        m = im[b]
        c = ic[b]
        if not periodic:
            if c != last_c:  # neighbouring points mostly share the controller
                _controller_products(Cc[c, 0], Dc[c, 0], Ec[c, 0], ED, Wq)
                last_c = c
            _assemble_with(M, Phi[p], Gw[p], Mp[m], Ac[c, 0], Bc[c, 0], d, ED, Wp, Wq)
        else:
            for ph in range(P):
                _assemble_into(
                    maps[ph],
                    Phi[p],
                    Gw[p],
                    Mp[m],
                    Ac[c, ph],
                    Bc[c, ph],
                    Cc[c, ph],
                    Dc[c, ph],
                    Ec[c, ph],
                    d,
                    ED,
                    Wp,
                    Wq,
                )
            for i in range(n):
                for j in range(n):
                    M[i, j] = 1.0 if i == j else 0.0
            for k in range(schedule.shape[0]):
                F = maps[schedule[k]]
                for i in range(n):
                    for j in range(n):
                        acc = 0.0
                        for q in range(n):
                            acc += F[i, q] * M[q, j]
                        tmp[i, j] = acc
                for i in range(n):
                    for j in range(n):
                        M[i, j] = tmp[i, j]
        flag[b] = -1
        if fast:
            f = -1
            if _delta_charpoly(M, T[b], work, P2, cp):
                f = _circle_flag(cp, n, T[b], boundary, band, hint, d1, R1, row0, row1)
            if f >= 0:
                hint = f
                flag[b] = f
                ok[b] = True
                radius[b] = np.nan
                abscissa[b] = np.nan
                continue
        good = _eig_one(M, work, wr, wi)
        ok[b] = good
        rho, alpha = extremes(wr, wi, n)
        radius[b] = rho if good else np.nan
        abscissa[b] = alpha if good else np.nan
