"""Contact switches inside a sample, against an independent event-located integrator.

Reference: ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12) on the continuous
plant of physics.md section 1, ``M_r a + D_r v + K_r x = u + f_ext`` with the
unilateral surface ``f_ext = -(K_e (x - x_e) + D_e v)`` while ``x > x_e`` and
``K_e (x - x_e) + D_e v > 0``, each switch located by a terminal event on
``min(x - x_e, K_e (x - x_e) + D_e v)``. The sampled law is stepped by hand here
(impedance PD of physics.md section 1 on the backward-difference velocity, held
over each sample), without the simulator's kernel or its matrices.

The grid reaches contact frequencies far above the Nyquist rate (up to 57 x
``1 / (2 T_s)``), where several contact oscillations, bounces and releases fall
inside one sample.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from compliant.models.parameters import ParameterError
from compliant.simulate.engine import simulate
from tests.conftest import vary


def reference_impedance(sc, n: int) -> np.ndarray:
    """Sampled positions of the PD impedance loop, integrated with located events."""
    r, e, t = sc.robot, sc.environment, sc.target
    M, Dr, Kr = r.mass, r.damping, r.stiffness
    Ke, De, xe = e.stiffness, e.damping, e.position
    Kd, Dd, xd = t.stiffness, t.damping, sc.reference.position
    T = sc.control.sample_time

    def rhs(_t, y, u, contact):
        f = -(Ke * (y[0] - xe) + De * y[1]) if contact else 0.0
        return [y[1], (u + f - Dr * y[1] - Kr * y[0]) / M]

    def guard(_t, y, u, contact):
        return min(y[0] - xe, Ke * (y[0] - xe) + De * y[1])

    guard.terminal = True
    y = np.array([sc.simulation.initial_position, 0.0])
    contact = bool(guard(0, y, 0, 0) > 0)
    x_prev = y[0]
    xs = np.empty(n)
    for k in range(n):
        xs[k] = y[0]
        v_hat = (y[0] - x_prev) / T
        x_prev = y[0]
        u = Kd * (xd - y[0]) - Dd * v_hat
        t0, t1 = k * T, (k + 1) * T
        while t0 < t1:
            guard.direction = -1.0 if contact else 1.0
            sol = solve_ivp(
                rhs,
                (t0, t1),
                y,
                method="DOP853",
                rtol=1e-12,
                atol=1e-16,
                args=(u, contact),
                events=guard,
            )
            y, t0 = sol.y[:, -1], sol.t[-1]
            if sol.status == 1:
                contact = not contact
    return xs


# (robot mass kg, surface stiffness N/m, sample time s, duration s)
GRID = [
    (0.5, 1e5, 1e-3, 0.15),
    (0.5, 1e7, 4e-3, 0.3),
    (5.0, 1e7, 4e-3, 0.3),
    (0.5, 1e7, 1e-3, 0.2),
    (5.0, 1e8, 2e-3, 0.2),
    (0.5, 1e9, 4e-3, 0.1),
]


def test_grid_reaches_far_above_nyquist():
    ratio = [math.sqrt(k / m) / (2 * math.pi) * 2 * T for m, k, T, _ in GRID]
    assert min(ratio) < 1 and max(ratio) > 50


@pytest.mark.parametrize(("mass", "stiffness", "sample_time", "duration"), GRID)
def test_bouncing_contact_matches_event_located_integrator(
    lesson, mass, stiffness, sample_time, duration
):
    sc = vary(
        lesson,
        robot__mass=mass,
        environment__stiffness=stiffness,
        environment__position=0.01,
        control__sample_time=sample_time,
        simulation__duration=duration,
    )
    n = int(round(duration / sample_time)) + 1
    ref = reference_impedance(sc, n)
    got = simulate(sc, "impedance")
    assert got.contact_switches >= 2  # it bounces: onset and release inside samples
    np.testing.assert_allclose(got.x, ref, rtol=0, atol=1e-9)


def test_plant_too_fast_for_the_substeps_is_refused(lesson):
    sc = vary(lesson, robot__mass=1e-6, environment__stiffness=1e12, control__sample_time=0.1)
    with pytest.raises(ParameterError, match=r"control.sample_time = 0.1: .* too fast"):
        simulate(sc, "impedance")
