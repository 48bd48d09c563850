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
