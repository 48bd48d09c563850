"""Sampled-data simulation against independent values.

References: closed-form steady states (series springs; physics.md section 2),
the lesson's examples with physical signs (physics.md section 2 items 1 and 4),
python-control's response of the same sampled closed loop built from its own
primitives (``ss``, ``c2d``, ``feedback``), SciPy's DOP853 re-integration with
contact events (energy audit).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from compliant.models.parameters import Interface
from compliant.simulate.energy import audit
from compliant.simulate.engine import simulate
from tests.conftest import vary


def test_lesson_impedance_settles_at_series_spring_value(lesson):
    # physics.md section 2 item 1: x = K_d x_d / (K_d + K_e) = 0.014286 m.
    r = simulate(lesson, "impedance")
    assert r.stable and r.diverged_at is None
    assert r.final_position == pytest.approx(200 * 0.05 / 700, rel=1e-6)
    assert r.final_position == pytest.approx(0.014286, abs=5e-7)
    assert r.final_force == pytest.approx(-500 * 200 * 0.05 / 700, rel=1e-6)


@pytest.mark.parametrize("Kp", [1e4, 1e5, 1e6])
def test_admittance_steady_state_includes_servo_spring(lesson, Kp):
    # K_d (x_c - x_d) = f_ext, Kp (x_c - x) + f_ext = 0, f_ext = -K_e x:
    # x = x_d / (1 + K_e/K_d + K_e/Kp) (three springs in series).
    sc = vary(
        lesson,
        robot__position_loop__stiffness=Kp,
        robot__position_loop__damping=2 * np.sqrt(Kp * 5.0),
    )
    r = simulate(sc, "admittance")
    expected = 0.05 / (1 + 500 / 200 + 500 / Kp)
    assert r.stable
    assert r.final_position == pytest.approx(expected, rel=1e-6)
    assert r.final_force == pytest.approx(-500 * expected, rel=1e-6)


def test_position_hardware_admittance_steady_state(lesson):
    sc = vary(
        lesson,
        robot__interface=Interface.POSITION,
        robot__stiffness=50.0,
        environment__position=0.01,
    )
    r = simulate(sc, "admittance")
    Kp, Ke, Kd, Kr, xe, xd = 1e5, 500.0, 200.0, 50.0, 0.01, 0.05
    # Kp (x_d + f/K_d - x) + f - K_r x = 0 with f = -K_e (x - x_e).
    x = (Kp * xd + (Kp / Kd + 1) * Ke * xe) / (Kp + Kr + (Kp / Kd + 1) * Ke)
    assert r.final_position == pytest.approx(x, rel=1e-6)


@pytest.mark.parametrize("arch", ["impedance", "admittance"])
def test_free_motion_reaches_reference_with_zero_force(lesson, arch):
    sc = vary(lesson, environment__position=0.5, simulation__duration=7.0)
    r = simulate(sc, arch)
    assert r.stable
    assert r.final_position == pytest.approx(0.05, rel=1e-6)
    assert np.all(r.f_ext == 0.0)
    assert r.peak_force == 0.0


@pytest.mark.parametrize("arch", ["impedance", "admittance"])
def test_environment_never_pulls(lesson, arch):
    # A fast oscillating reference makes the robot leave the surface repeatedly.
    traj = [(0.0, 0.0), (0.1, 0.05), (0.2, -0.05), (0.3, 0.05), (0.4, -0.05), (0.5, 0.0)]
    sc = vary(
        lesson,
        reference__trajectory=tuple(traj),
        environment__damping=200.0,
        simulation__duration=1.0,
    )
    r = simulate(sc, arch)
    assert np.all(r.f_ext <= 0.0)
    assert r.contact_switches >= 4


def test_lesson_admittance_example_is_unstable(lesson):
    # physics.md section 2 item 4: P-only servo Kp = 1000, M_d = 2 < M_r = 5:
    # continuous poles 2.86 +/- 17.4j; the run must be reported unstable.
    sc = vary(
        lesson,
        robot__interface=Interface.POSITION,
        robot__position_loop__stiffness=1000.0,
        robot__position_loop__damping=0.0,
    )
    r = simulate(sc, "admittance")
    assert not r.stable


def test_divergence_is_reported_with_its_time(lesson):
    # A 1 kHz impedance loop with K_d far above the Colgate-Schenkel range.
    sc = vary(lesson, target__stiffness=5e5, target__damping=0.0, robot__damping=0.0)
    r = simulate(sc, "impedance")
    assert not r.stable
    assert r.diverged_at is not None and 0 < r.diverged_at < sc.simulation.duration
    assert "unstable" in r.divergence_reason
    assert np.all(np.isfinite(r.table()))
    assert r.final_position is None


def _sampled_impedance_loop_pc(sc):
    """The sampled impedance loop from python-control primitives alone."""
    M, Dr = sc.robot.mass, sc.robot.damping
    Ke, De = sc.environment.stiffness, sc.environment.damping
    Kd, Dd, T = sc.target.stiffness, sc.target.damping, sc.control.sample_time
    plant = control.ss(
        [[0, 1], [-Ke / M, -(Dr + De) / M]], [[0], [1 / M]], np.eye(2), np.zeros((2, 1))
    )
    pd = control.c2d(plant, T, "zoh")
    # u_k = Kd (xd - x_k) - Dd (x_k - x_{k-1}) / T  ; state x_{k-1}; inputs [x, xd]
    ctrl = control.ss([[0.0]], [[1.0, 0.0]], [[Dd / T]], [[-Kd - Dd / T, Kd]], dt=T)
    # close: plant input u; controller inputs [x_k, x_d]
    sys = control.interconnect(
        [
            control.ss(
                pd.A, pd.B, pd.C, pd.D, dt=T, inputs=["u"], outputs=["x", "v"], name="plant"
            ),
            control.ss(
                ctrl.A, ctrl.B, ctrl.C, ctrl.D, dt=T, inputs=["x", "xd"], outputs=["u"], name="ctrl"
            ),
        ],
        inplist=["xd"],
        outlist=["x"],
        check_unused=False,  # the plant's velocity output is not fed back
        dt=T,
    )
    return sys


def test_linear_case_matches_python_control_response(lesson):
    # Start inside the surface (x_e = -0.02) so the contact never opens: linear.
    sc = vary(
        lesson,
        environment__position=0.0,
        simulation__initial_position=0.01,
        simulation__duration=1.0,
        environment__damping=10.0,
    )
    r = simulate(sc, "impedance")
    assert np.all(r.contact == 1.0)
    sys = _sampled_impedance_loop_pc(sc)
    n = len(r.t)
    # state order of interconnect: plant (x, v), ctrl (x_prev)
    resp = control.forced_response(sys, T=r.t, U=np.full(n, 0.05), X0=[0.01, 0.0, 0.01])
    np.testing.assert_allclose(r.x, resp.outputs, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(
    "arch,interface",
    [("impedance", "torque"), ("admittance", "torque"), ("admittance", "position")],
)
def test_energy_balance(lesson, arch, interface):
    sc = vary(
        lesson,
        robot__interface=Interface(interface),
        simulation__duration=0.6,
        robot__force_limit=8.0 if interface == "position" else None,
        environment__stiffness=5e4,
    )
    r = simulate(sc, arch)
    a = audit(sc, r)
    scale = abs(a.actuator_work) + abs(a.environment_work) + abs(a.robot_dissipation)
    assert scale > 0
    # The stated tolerance: 1e-7 of the energy turned over, plus 1e-12 J (an Euler
    # integration of the plant at 1 kHz misses by about 1e-3).
    assert abs(a.residual) <= 1e-7 * scale + 1e-12
    assert a.max_state_error < 1e-9


def test_delay_shifts_command_by_whole_samples(lesson):
    # In free space with an ideal torque loop the first nonzero command is applied
    # d samples late: the motion starts d samples later, shape otherwise identical.
    base = vary(lesson, environment__position=1.0, simulation__duration=0.2)
    r0 = simulate(base, "impedance")
    r2 = simulate(vary(base, control__delay_steps=2), "impedance")
    assert r0.x[1] > 0 and r2.x[1] == 0 and r2.x[2] == 0 and r2.x[3] > 0
    assert r2.x[3] == pytest.approx(r0.x[1], rel=1e-12)


def test_first_difference_velocity_is_zero(lesson):
    # At rest before t = 0: the first command has no velocity term.
    r = simulate(vary(lesson, environment__position=1.0), "impedance")
    assert r.u[0] == pytest.approx(200 * 0.05)


def test_force_limit_saturates_command(lesson):
    sc = vary(lesson, robot__force_limit=3.0)
    r = simulate(sc, "impedance")
    assert np.max(np.abs(r.u)) == pytest.approx(3.0)


def test_velocity_limit_clips_virtual_velocity(lesson):
    sc = vary(lesson, robot__velocity_limit=0.04, environment__position=1.0)
    r = simulate(sc, "admittance")
    assert np.max(np.abs(r.v_c)) == pytest.approx(0.04, rel=1e-12)
    assert r.final_position == pytest.approx(0.05, rel=1e-4)


#: A reference moving at 0.2 m/s, five times the limit, then held.
MOVING = ((0.0, 0.0), (0.25, 0.05))


@pytest.mark.parametrize("reference", ["constant", "moving"])
@pytest.mark.parametrize("spring", ["virtual", "measured"])
@pytest.mark.parametrize("interface", ["torque", "position"])
@pytest.mark.parametrize("method", ["exact", "tustin", "euler", "semi-implicit-euler"])
def test_velocity_limit_limits_the_commanded_motion(lesson, interface, method, spring, reference):
    # Unlimited, this admittance commands x_c at up to 0.065 m/s (virtual spring) or
    # jumps to the reference (measured spring, whose command is x_d + offset); with
    # a 0.04 m/s limit neither v_c nor the commanded position's motion per sample,
    # from the idle command x(0) on, may exceed it.
    limit = 0.04
    sc = vary(
        lesson,
        robot__velocity_limit=limit,
        robot__interface=interface,
        environment__position=1.0,
        control__admittance_discretization=method,
        control__admittance_spring=spring,
        target__mass=5.0,
        simulation__duration=2.0,
        reference__trajectory=MOVING if reference == "moving" else None,
    )
    x0 = sc.simulation.initial_position
    free = simulate(vary(sc, robot__velocity_limit=None), "admittance")
    T = sc.control.sample_time
    assert np.max(np.abs(np.diff(free.x_c, prepend=x0))) / T > 1.5 * limit  # active
    r = simulate(sc, "admittance")
    speed = np.abs(np.diff(r.x_c, prepend=x0)) / T
    assert np.max(speed) <= limit * (1 + 1e-9)
    assert np.max(speed) == pytest.approx(limit, rel=1e-6)
    assert np.max(np.abs(r.v_c)) <= limit
    # x_c starts from x(0): after k + 1 samples it is at most (k + 1) T limit away.
    k = np.arange(1, len(r.x_c) + 1)
    assert np.all(np.abs(r.x_c - x0) <= k * T * limit * (1 + 1e-9) + 1e-15)
    assert r.final_position == pytest.approx(0.05, abs=1e-3)


@pytest.mark.parametrize("reference", [((0.0, 0.0), (0.25, 0.05)), ((0.0, 0.0), (2.0, 0.4))])
def test_velocity_limited_measured_spring_against_an_independent_loop(lesson, reference):
    # ros2_controllers' update (admittance_rule_impl.hpp, calculate_admittance_rule:
    # a = (f - D v_a - K (x - x_d)) / M; v_a += a T; p_a += v_a T; command x_d + p_a,
    # v_d + v_a) with the commanded motion limited: v_c to +-limit, x_c to within
    # limit T of the previous command (the idle x(0) first), and the offset state
    # set to the limited command less the reference. Plant: position hardware in
    # free space, M x'' + D x' = Kp (x_c - x) + Kv (v_c - v), integrated exactly
    # over each held sample. The second reference moves at 0.2 m/s for the whole
    # run (v_d != 0 throughout: v_a = v_c - v_d, not v_c).
    from scipy.linalg import expm

    limit = 0.04
    sc = vary(
        lesson,
        robot__velocity_limit=limit,
        robot__interface="position",
        environment__position=1.0,
        control__admittance_discretization="semi-implicit-euler",
        control__admittance_spring="measured",
        simulation__duration=1.5,
        reference__trajectory=reference,
    )
    r = simulate(sc, "admittance")
    M, D, Kp, Kv = 5.0, 2.0, 1.0e5, 1414.0
    Md, Dd, Kd = 2.0, 30.0, 200.0
    T = sc.control.sample_time
    F = np.zeros((4, 4))
    F[0, 1] = 1.0
    F[1] = [-Kp / M, -(D + Kv) / M, Kp / M, Kv / M]
    Phi = expm(F * T)
    tp = np.array([p[0] for p in reference])
    xp = np.array([p[1] for p in reference])
    slope = (xp[1] - xp[0]) / (tp[1] - tp[0])
    s = np.array([0.0, 0.0, 0.0, 0.0])
    p_a = v_a = 0.0
    prev = 0.0
    xs, xcs = [], []
    for k in range(len(r.t)):
        t = k * T
        x_d = float(np.interp(t, tp, xp))
        v_d = slope if t < tp[-1] else 0.0
        a = (0.0 - Dd * v_a - Kd * (s[0] - x_d)) / Md
        v_a += a * T
        p_a += v_a * T
        v_c = min(max(v_d + v_a, -limit), limit)
        x_c = min(max(x_d + p_a, prev - limit * T), prev + limit * T)
        v_a, p_a, prev = v_c - v_d, x_c - x_d, x_c
        xs.append(s[0])
        xcs.append(x_c)
        s[2:] = x_c, v_c
        s = Phi @ s
    assert np.max(np.abs(np.diff(xcs, prepend=0.0))) / T == pytest.approx(limit, rel=1e-9)
    np.testing.assert_allclose(r.x_c, xcs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.x, xs, rtol=0, atol=1e-9)


def test_overshoot_and_settling_match_the_continuous_second_order_response(lesson):
    # Free space, PD impedance: M_r x'' + (D_r + D_d) x' + K_d x = K_d x_d. At 10 kHz the
    # sampled loop is close to continuous; the reference is SciPy's step response.
    from scipy import signal

    sc = vary(
        lesson,
        environment__position=1.0,
        control__sample_time=1e-4,
        control__velocity_estimate="measured",
        simulation__duration=4.0,
    )
    r = simulate(sc, "impedance")
    M, D, K = 5.0, 32.0, 200.0
    zeta = D / (2 * np.sqrt(M * K))
    assert r.overshoot == pytest.approx(np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rel=0.01)
    t = np.linspace(0, 4.0, 400001)
    _, y = signal.step(signal.lti([K], [M, D, K]), T=t)
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    assert r.settling_time == pytest.approx(t[outside[-1]], abs=5e-3)
