"""The eigenvalue-free stability flag against dense eigenvalues (LAPACK ``dgeev``).

:func:`compliant.analysis.fastlinalg.circle_flags` decides ``rho(A) < r`` from
the Routh array of the characteristic polynomial of ``(A - I) / T`` (delta
operator). The reference is ``np.abs(np.linalg.eigvals(A)).max(-1)``; the flag
must equal ``rho < r`` wherever ``|rho - r|`` exceeds the band it is given and
may only abstain (-1) where the eigenvalues are then used. Matrices: random
ones, exact ZOH discretisations of continuous systems with poles over four
decades (eigenvalues crowded at ``z = 1`` as ``T -> 0``, where plain
``det(zI - A)`` coefficients fail), and matrices built with a prescribed
spectral radius ``1 +- 10**-k`` on either side of the band.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
import scipy.linalg

from compliant.analysis import fastlinalg
from compliant.analysis.loops import closed_loop
from compliant.analysis.maps import FLAG_BAND, RADIUS_TOL, loop_extremes, make_axis, stability_map
from compliant.models.batch import ParameterBatch

BOUNDARY = 1.0 - RADIUS_TOL


def _dense_radius(A: np.ndarray) -> np.ndarray:
    return np.abs(np.linalg.eigvals(A)).max(-1)


def _check(flag: np.ndarray, rho: np.ndarray, boundary: float, band: float) -> None:
    clear = np.abs(rho - boundary) > band
    decided = flag >= 0
    # Outside the band every verdict is the eigenvalues'; inside it the test
    # abstains (the caller computes eigenvalues), except within rounding of
    # the band's own edges.
    np.testing.assert_array_equal(flag[decided & clear] == 1, rho[decided & clear] < boundary)
    assert np.all(np.abs(rho[decided & ~clear] - boundary) > 0.99 * band)
    # Abstaining is the exception (rounding), not the rule, away from the band.
    assert (~decided & (np.abs(rho - boundary) > 2 * band)).mean() < 0.01


def _block_matrix(rng: np.random.Generator, z: list[complex]) -> np.ndarray:
    """A real matrix with eigenvalues ``z`` (conjugate pairs for complex ones), random basis."""
    blocks = []
    for v in z:
        if abs(v.imag) > 0:
            blocks.append(np.array([[v.real, v.imag], [-v.imag, v.real]]))
        else:
            blocks.append(np.array([[v.real]]))
    D = scipy.linalg.block_diag(*blocks)
    V = rng.standard_normal(D.shape) + 2 * np.eye(D.shape[0])
    return V @ D @ np.linalg.inv(V)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_random_matrices(n):
    rng = np.random.default_rng(n)
    N = 2000
    A = rng.standard_normal((N, n, n)) * rng.uniform(0.05, 0.6, (N, 1, 1))
    A += np.eye(n) * rng.uniform(0.3, 1.0, (N, 1, 1))
    T = 10 ** rng.uniform(-4, -2, N)
    flag = fastlinalg.circle_flags(A, T, 1.0, 1e-9)
    _check(flag, _dense_radius(A), 1.0, 1e-9)


@pytest.mark.parametrize("T", [1e-5, 1e-4, 1e-3, 1e-2])
def test_sampled_continuous_systems_crowded_at_one(T):
    """ZOH of continuous systems with poles from 1 to 1e4 rad/s, some barely (un)stable."""
    rng = np.random.default_rng(int(1 / T))
    mats = []
    for _ in range(300):
        n = int(rng.integers(2, 8))
        poles: list[complex] = []
        while 2 * sum(1 for p in poles if p.imag) + sum(1 for p in poles if not p.imag) < n:
            mag = 10 ** rng.uniform(0, 4)
            sign = rng.choice([1.0, -1.0], p=[0.8, 0.2])
            left = n - (2 * sum(1 for p in poles if p.imag) + sum(1 for p in poles if not p.imag))
            if left >= 2 and rng.random() < 0.6:
                poles.append(complex(-sign * mag * 10 ** rng.uniform(-6, 0), mag))
            else:
                poles.append(complex(-sign * mag * 10 ** rng.uniform(-6, 0), 0.0))
        Ac = _block_matrix(rng, poles)
        mats.append(scipy.linalg.expm(Ac * T))
    flag = np.array([fastlinalg.circle_flags(A, T, BOUNDARY, FLAG_BAND) for A in mats])
    rho = np.array([_dense_radius(A) for A in mats])
    assert 0.1 < (rho < BOUNDARY).mean() < 0.9
    _check(flag, rho, BOUNDARY, FLAG_BAND)


@pytest.mark.parametrize("k", [6, 7, 8, 9, 10, 12])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_prescribed_radius_either_side_of_the_boundary(k, side):
    """Dominant eigenvalue ``(1 + side 10**-k) e^{j theta}``, the rest well inside."""
    rng = np.random.default_rng(k * 7 + int(side > 0))
    A, T = [], []
    for _ in range(100):
        t = 10 ** rng.uniform(-4, -2)
        theta = 10 ** rng.uniform(-4, 0)
        r = 1.0 + side * 10.0**-k
        z = [r * np.exp(1j * theta) if rng.random() < 0.7 else complex(r, 0.0)]
        for _ in range(int(rng.integers(1, 4))):
            z.append(complex(rng.uniform(0.0, 0.98) * np.exp(1j * rng.uniform(0, np.pi))))
        A.append(_block_matrix(rng, z))
        T.append(t)
    flag = np.array([fastlinalg.circle_flags(a, t, 1.0, 1e-9) for a, t in zip(A, T, strict=True)])
    rho = np.array([_dense_radius(a) for a in A])
    _check(flag, rho, 1.0, 1e-9)
    if k <= 8:  # well outside the band: always decided
        assert np.all(flag >= 0)


def test_non_finite_and_marginal_matrices_abstain():
    bad = np.array([[[np.nan, 0.0], [0.0, 0.5]]])
    assert fastlinalg.circle_flags(bad, 1e-3, 1.0, 1e-9)[0] == -1
    # A free mass under ZOH: eigenvalue 1 twice, on the boundary.
    T = 1e-3
    free = np.array([[[1.0, T], [0.0, 1.0]]])
    assert fastlinalg.circle_flags(free, T, 1.0, 1e-9)[0] == -1
    assert fastlinalg.circle_flags(free, T, 1.0 - 1e-6, 1e-9)[0] == 0
    assert fastlinalg.circle_flags(free, T, 1.0 + 1e-6, 1e-9)[0] == 1


@pytest.mark.parametrize("arch", ["impedance", "admittance", "hybrid"])
def test_loop_flags_match_lapack_on_random_closed_loops(lesson, arch):
    """``loop_extremes(radius=False)`` against ``dgeev`` on ``closed_loop`` (random parameters)."""
    sc = lesson.replace(**{"control.hybrid_duty": 0.5}) if arch == "hybrid" else lesson
    rng = np.random.default_rng(len(arch))
    n = 1000
    over = {
        "environment.stiffness": 10 ** rng.uniform(1, 7, n),
        "environment.damping": 10 ** rng.uniform(-1, 2, n),
        "target.mass": 10 ** rng.uniform(-0.5, 1.5, n),
        "target.damping": 10 ** rng.uniform(0, 2.5, n),
        "target.stiffness": 10 ** rng.uniform(0, 3.5, n),
        "control.sample_time": 10 ** rng.uniform(-4, -2, n),
    }
    pb = ParameterBatch(sc, over)
    fast = loop_extremes(pb, arch, radius=False)
    dense = loop_extremes(pb, arch)
    ev = np.linalg.eigvals(closed_loop(pb, arch).A)
    rho = np.abs(ev).max(-1) ** (1.0 / dense.period)
    clear = np.abs(rho - BOUNDARY) > FLAG_BAND
    np.testing.assert_array_equal(fast.stable[clear], (rho < BOUNDARY)[clear])
    np.testing.assert_array_equal(fast.stable, dense.stable)
    if arch == "hybrid":  # periodic: every point has its eigenvalues
        assert fast.flag is None
        return
    assert fast.flag is not None
    got = fast.flag < 0
    assert got.mean() < 0.05 and np.isnan(fast.radius[~got]).all()
    np.testing.assert_allclose(fast.radius[got], dense.radius[got], rtol=1e-12)


def test_flag_only_map_equals_the_dense_map(lesson):
    x = make_axis(lesson, "environment.stiffness", np.geomspace(1e2, 1e7, 60), log=True)
    y = make_axis(lesson, "control.sample_time", np.geomspace(1e-4, 1e-2, 50), log=True)
    dense = stability_map(lesson, "admittance", x, y, passive=False)
    fast = stability_map(lesson, "admittance", x, y, passive=False, radius=False)
    assert dense.spectral_radius is not None and fast.spectral_radius is not None
    assert 0.1 < dense.stable.mean() < 0.9  # both regions present
    np.testing.assert_array_equal(fast.stable, dense.stable)
    shown = np.isfinite(fast.spectral_radius)
    np.testing.assert_allclose(
        fast.spectral_radius[shown], dense.spectral_radius[shown], rtol=0, atol=1e-12
    )


# ----------------------------------------------------------- the 2-state ZOH


def _mass_spring(M: float, D: float, K: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[0.0, 1.0], [-K / M, -D / M]]), np.array([[0.0], [1.0 / M]])


@pytest.mark.parametrize("T", [1e-6, 1e-3, 0.05])
def test_zoh2_closed_forms(T):
    """Undamped oscillator, free mass, pure damper: ZOH from their textbook closed forms."""
    M = 2.0
    for w in (0.3, 40.0, 3e3):  # M x'' + M w^2 x = u
        A, B = _mass_spring(M, 0.0, M * w * w)
        Phi, G = fastlinalg.zoh2(A, B, T)
        c, s = np.cos(w * T), np.sin(w * T)
        np.testing.assert_allclose(Phi, [[c, s / w], [-w * s, c]], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(
            G[:, 0], [2 * np.sin(w * T / 2) ** 2 / (w * w * M), s / (w * M)], rtol=1e-12
        )
    A, B = _mass_spring(M, 0.0, 0.0)  # free mass: x = u t^2 / 2M
    Phi, G = fastlinalg.zoh2(A, B, T)
    np.testing.assert_array_equal(Phi, [[1.0, T], [0.0, 1.0]])
    np.testing.assert_allclose(G[:, 0], [T * T / (2 * M), T / M], rtol=1e-15)
    for D in (1e-3, 10.0, 1e6):  # a damper alone: v' = -(D/M) v + u/M
        a = D / M
        A, B = _mass_spring(M, D, 0.0)
        Phi, G = fastlinalg.zoh2(A, B, T)
        e = -np.expm1(-a * T)  # 1 - e^{-aT}
        np.testing.assert_allclose(Phi, [[1.0, e / a], [0.0, 1.0 - e]], rtol=1e-13, atol=1e-300)
        # x = (T - (1 - e^{-aT}) / a) / (a M), in 40 digits (it cancels as aT -> 0).
        am, Tm = mpmath.mpf(a), mpmath.mpf(T)
        with mpmath.workdps(40):
            x = float((Tm + mpmath.expm1(-am * Tm) / am) / (am * M))
        # Normwise, as any exponential (|F| ~ T, |B| = 1/M): F's entries cancel at large aT.
        ref = np.array([x, e / (a * M)])
        np.testing.assert_allclose(G[:, 0], ref, rtol=1e-13, atol=1e-15 * T / M)


def test_zoh2_matches_the_general_exponential():
    """Against ``scipy.linalg.expm`` of the augmented matrix, over every regime.

    Complex, real and (nearly) repeated eigenvalues, stiff contacts and heavy
    damping, 2 inputs (a position servo); normwise to 5e-13 of ``|Phi|`` and
    of ``|F| |B|`` (``F = int_0^T e^{At} dt``; ``expm`` itself is off by up to
    6e-12 on the stiffest of these, where the argument ``w T`` is in the
    hundreds).
    """
    rng = np.random.default_rng(3)
    A, B, T = [], [], []
    for _ in range(400):
        M = 10 ** rng.uniform(-1, 2)
        K = 10 ** rng.uniform(-2, 8) * rng.choice([0, 1, 1, 1])
        D = 10 ** rng.uniform(-3, 5) * rng.choice([0, 1, 1])
        if rng.random() < 0.2:
            D = 2 * np.sqrt(K * M) * (1 + 10 ** rng.uniform(-12, -2) * rng.choice([-1, 1]))
        a, _ = _mass_spring(M, D, K)
        A.append(a)
        B.append(np.array([[0.0, 0.0], [1.0 / M, 3.0 / M]]))
        T.append(10 ** rng.uniform(-6, -1.5))
    A, B, T = np.array(A), np.array(B), np.array(T)
    Phi, G = fastlinalg.zoh2(A, B, T)
    for i in range(len(T)):
        aug = np.zeros((4, 4))
        aug[:2, :2], aug[:2, 2:] = A[i], B[i]
        E = scipy.linalg.expm(aug * T[i])
        aug[:2, 2:] = np.eye(2)
        F = scipy.linalg.expm(aug * T[i])[:2, 2:]  # int_0^T e^{At} dt: Gamma = F B
        scale = max(1.0, np.abs(E[:2, :2]).max())
        assert np.abs(Phi[i] - E[:2, :2]).max() <= 5e-13 * scale, (A[i], T[i])
        gscale = np.abs(F).max() * np.abs(B[i]).max()
        assert np.abs(G[i] - E[:2, 2:]).max() <= 5e-13 * gscale, (A[i], T[i])
    # Broadcasting: one plant, many sample times.
    Pb, Gb = fastlinalg.zoh2(A[0], B[0], T[:, None])
    assert Pb.shape == (len(T), 1, 2, 2) and Gb.shape == (len(T), 1, 2, 2)
    assert np.isnan(fastlinalg.zoh2(A[0], B[0], np.inf)[0]).all()


# --------------------------------------------------- loops near the boundary


@pytest.mark.parametrize("arch", ["impedance", "admittance"])
def test_loop_flags_survive_diagonal_scaling(lesson, arch):
    """A diagonal similarity (1e+-9) changes no eigenvalue, so it must change no flag."""
    rng = np.random.default_rng(11 + len(arch))
    n = 1500
    over = {
        "environment.stiffness": 10 ** rng.uniform(1, 7, n),
        "target.damping": 10 ** rng.uniform(0, 2.5, n),
        "target.stiffness": 10 ** rng.uniform(1, 6, n),
        "control.sample_time": 10 ** rng.uniform(-4, -2, n),
    }
    A = closed_loop(ParameterBatch(lesson, over), arch).A
    rho = _dense_radius(A)
    assert 0.05 < (rho < BOUNDARY).mean() < 0.95
    for dec in (3, 9):
        d = 10 ** rng.uniform(-dec, dec, A.shape[:-1])
        scaled = A * d[..., :, None] / d[..., None, :]
        flag = fastlinalg.circle_flags(scaled, over["control.sample_time"], BOUNDARY, FLAG_BAND)
        _check(flag, rho, BOUNDARY, FLAG_BAND)


@pytest.mark.parametrize(
    "arch, key", [("impedance", "target.stiffness"), ("admittance", "environment.stiffness")]
)
def test_loop_flags_at_the_stability_edge(lesson, arch, key):
    """Loops a relative ``10**-k`` of a stiffness either side of their own stability edge.

    For random targets and sample times, the stiffness (the target's for
    impedance, the environment's for admittance) where the dense spectral
    radius crosses ``1 - RADIUS_TOL`` is found by bisection on LAPACK's
    eigenvalues of ``closed_loop``; the flag-only pass must then agree with
    those eigenvalues at every point whose radius is outside the band, however
    close, and inside it compute eigenvalues, whose radius is LAPACK's to 1e-12
    (there the flag may differ: the radius is within rounding of the boundary).
    """
    rng = np.random.default_rng(21 + len(arch))
    base = {
        "target.damping": 10 ** rng.uniform(0.5, 2, 40),
        "target.mass": 10 ** rng.uniform(-0.3, 1, 40),
        "control.sample_time": 10 ** rng.uniform(-4, -2, 40),
    }

    def rho_of(K: np.ndarray) -> np.ndarray:
        pb = ParameterBatch(lesson, {**base, key: K})
        return _dense_radius(closed_loop(pb, arch).A)

    lo, hi = np.full(40, 1e0), np.full(40, 1e10)
    keep = (rho_of(lo) < BOUNDARY) & (rho_of(hi) >= BOUNDARY)
    assert keep.sum() >= 20
    for _ in range(60):  # geometric bisection to ~1e-15 relative
        mid = np.sqrt(lo * hi)
        below = rho_of(mid) < BOUNDARY
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    ks = np.array([1e-3, 1e-6, 1e-9, 1e-12, 0.0])
    K = lo[:, None] * (1 + np.concatenate([-ks, ks[:-1]]))[None, :]
    sel = {k: np.broadcast_to(np.asarray(v)[:, None], K.shape)[keep] for k, v in base.items()}
    pb = ParameterBatch(lesson, {**sel, key: K[keep]})
    rho = _dense_radius(closed_loop(pb, arch).A)
    fast = loop_extremes(pb, arch, radius=False)
    assert fast.flag is not None
    near = np.abs(rho - BOUNDARY) <= FLAG_BAND
    assert near.sum() > 20 and (~near).sum() > 100
    np.testing.assert_array_equal(fast.stable[~near], rho[~near] < BOUNDARY)
    # Inside the band: eigenvalues (of the same loop, its ZOH in closed form).
    assert np.all(fast.flag[near] < 0)
    np.testing.assert_allclose(fast.radius[near], rho[near], rtol=0, atol=1e-12)
