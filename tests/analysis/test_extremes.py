"""Analysis at the documented bounds: poles 1e15 apart are each computed accurately.

Reference: the closed form of the continuous PD impedance loop in contact,
``M_r s**2 + (D_r + D_d + D_e) s + (K_d + K_e) = 0`` (physics.md section 1), whose
slow root is ``-2 K / (D + sqrt(D**2 - 4 M K))`` (the cancellation-free form).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from compliant.analysis.summary import analyze_architecture, continuous_poles
from tests.conftest import vary


@pytest.mark.parametrize(
    "changes",
    [
        {"robot__mass": 1e-6, "environment__damping": 1e9},
        {"environment__damping": 1e9},
        {"robot__mass": 1e-6, "target__damping": 1e9},
    ],
)
def test_widely_separated_poles_are_stable_with_the_right_dominant_pole(lesson, changes):
    sc = vary(lesson, **changes)
    M = sc.robot.mass
    D = sc.robot.damping + sc.target.damping + sc.environment.damping
    K = sc.target.stiffness + sc.environment.stiffness
    root = math.sqrt(D * D - 4 * M * K)
    slow, fast = -2 * K / (D + root), -(D + root) / (2 * M)
    a = analyze_architecture(sc, "impedance").continuous
    assert a.stable
    assert a.dominant.pole.real == pytest.approx(slow, rel=1e-9)
    poles = np.sort(a.poles.real)
    np.testing.assert_allclose(poles, [fast, slow], rtol=1e-9)


def test_a_free_mass_keeps_its_pole_at_zero():
    A = np.array([[0.0, 1.0], [0.0, -8.4]])
    np.testing.assert_array_equal(np.sort(continuous_poles(A).real), [-8.4, 0.0])
