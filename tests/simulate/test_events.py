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

from compliant.io.scenario import dumps as dump
from compliant.models.parameters import ParameterError
from compliant.simulate.engine import simulate
from compliant.simulate.kernel import MAX_SWITCHES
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


def elastic_bounce_switches(M: float, K: float, F: float, gap: float, T: float) -> int:
    """Contact switches in ``[0, T)`` of a mass pushed by a constant ``F`` onto an undamped
    spring surface from ``gap`` outside it (closed form).

    Free flight to the surface: ``v_in = sqrt(2 F gap / M)`` at ``t_1 = M v_in / F``; in
    contact ``pen = F/K + A sin(w t - phi)`` with ``w = sqrt(K/M)``,
    ``A = sqrt((F/K)**2 + (v_in/w)**2)``, ``phi = atan2(F/K, v_in/w)``: back at the
    surface after ``(pi + 2 phi) / w``, leaving at ``v_in``; the flight between two
    contacts lasts ``2 M v_in / F``.
    """
    v = math.sqrt(2 * F * gap / M)
    w = math.sqrt(K / M)
    t_contact = (math.pi + 2 * math.atan2(F / K, v / w)) / w
    t_flight = 2 * M * v / F
    t, n = M * v / F, 0
    while True:
        for step in (t_contact, t_flight):
            if t >= T:
                return n
            n += 1
            t += step


def _chatter(lesson, sample_time):
    # A 1 g robot without damping pushed by the PD law's spring alone (D_d = 0) onto an
    # undamped 1e9 N/m surface from 1 nm outside: it bounces elastically every ~9.5 us,
    # about 2100 contact switches within a 10 ms sample.
    return vary(
        lesson,
        robot__mass=1e-3,
        robot__damping=0.0,
        environment__stiffness=1e9,
        environment__damping=0.0,
        environment__position=0.0,
        target__damping=0.0,
        reference__position=1e-3,
        simulation__initial_position=-1e-9,
        control__sample_time=sample_time,
        simulation__duration=sample_time,
    )


def test_switches_inside_one_sample_match_the_closed_form(lesson):
    # 2 ms: ~420 switches in the one simulated sample, each located (command held:
    # F = K_d (x_d - x(0))).
    sc = _chatter(lesson, 2e-3)
    F = sc.target.stiffness * (sc.reference.position - sc.simulation.initial_position)
    expected = elastic_bounce_switches(1e-3, 1e9, F, 1e-9, 2e-3)
    assert 100 < expected < MAX_SWITCHES
    r = simulate(sc, "impedance")
    assert r.diverged_at is None
    assert r.contact_switches == expected


def test_switching_too_fast_to_locate_stops_the_run_and_says_when_and_why(lesson, tmp_path):
    # 10 ms: more than MAX_SWITCHES switches inside the first sample. The run is not
    # accepted across them: it stops at the end of that sample, is not stable, and the
    # CLI says when and why (a result, exit 0, no traceback).
    import json

    from tests.cli.helpers import run

    sc = _chatter(lesson, 1e-2)
    F = sc.target.stiffness * (sc.reference.position - sc.simulation.initial_position)
    assert elastic_bounce_switches(1e-3, 1e9, F, 1e-9, 1e-2) > MAX_SWITCHES
    r = simulate(vary(sc, simulation__duration=0.1), "impedance")
    assert r.stable is False and r.diverged_at == pytest.approx(1e-2)
    assert r.final_position is None
    assert "cannot be located" in r.divergence_reason
    assert f"more than {MAX_SWITCHES}" in r.divergence_reason
    # Its switch count is the lower bound: none completed before, more than the cap in it.
    assert r.contact_switches == MAX_SWITCHES + 1
    path = tmp_path / "chatter.toml"
    path.write_text(dump(vary(sc, simulation__duration=0.1)))
    code, out, err = run("simulate", str(path), "--architecture", "impedance", "--json")
    assert code == 0, err
    res = json.loads(out)["impedance"]
    assert res["stable"] is False and res["diverged_at"] == pytest.approx(1e-2)
    assert "cannot be located" in res["divergence_reason"]
    assert res["contact_switches"] == MAX_SWITCHES + 1
    code, out, err = run("simulate", str(path), "--architecture", "impedance")
    assert code == 0 and "Traceback" not in out + err
    assert "cannot be located" in " ".join(out.split())
