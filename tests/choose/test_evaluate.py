"""The figures choose prints, each against an independent value."""

from __future__ import annotations

import math

import numpy as np
import pytest

from compliant.choose.evaluate import (
    damping_ratio,
    evaluate,
    noise_gain,
    omega_t_limit,
    rendering_error,
    stationary_covariance,
    target_force,
)
from compliant.choose.flow import decision_flow
from compliant.choose.tune import with_target
from compliant.models.parameters import Architecture, Discretization
from compliant.simulate.engine import simulate
from tests.conftest import vary


@pytest.mark.parametrize("arch", ["admittance", "impedance"])
def test_noise_gain_matches_monte_carlo_simulation(lesson, arch):
    # Linear prediction (Lyapunov) vs the simulator's actuator-force fluctuation
    # with white sensor noise, at rest in contact (start at the equilibrium).
    sc = vary(
        lesson,
        force_sensor__noise_std=2.0,
        simulation__duration=30.0,
        control__force_feedback=(arch == "impedance"),
        simulation__seed=7,
    )
    gain = noise_gain(sc, Architecture(arch))
    x_eq = simulate(vary(sc, force_sensor__noise_std=0.0), arch).final_position
    r = simulate(vary(sc, simulation__initial_position=x_eq), arch)
    u = r.u[len(r.u) // 3 :]
    assert np.std(u) == pytest.approx(gain * 2.0, rel=0.05)


def test_pd_impedance_reads_no_force_noise(lesson):
    assert noise_gain(vary(lesson, force_sensor__noise_std=1.0), Architecture.IMPEDANCE) == 0.0


def test_stationary_covariance_matches_the_series():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 4))
    A *= 0.97 / np.abs(np.linalg.eigvals(A)).max()
    Q = np.eye(4)
    P = sum(np.linalg.matrix_power(A, k) @ Q @ np.linalg.matrix_power(A, k).T for k in range(3000))
    np.testing.assert_allclose(stationary_covariance(A, Q), P, rtol=1e-9, atol=1e-12)


def test_rendering_error_of_pd_impedance_closed_form(lesson):
    # PD renders M_r s + (D_r + D_d) + K_d / s; against Z_d = M_d s + D_d + K_d / s the
    # relative error at w is |(M_r - M_d) j w + D_r| / |Z_d(jw)|: RMS over the same band.
    sc = vary(lesson, control__sample_time=1e-5)
    ev = evaluate(sc, "impedance", simulate_runs=False, passivity=False)
    t = sc.target
    w_ref = t.omega_n
    w = ev.rendered_omega
    sel = (w >= 0.1 * w_ref) & (w <= 10 * w_ref)
    Zd = t.mass * 1j * w[sel] + t.damping + t.stiffness / (1j * w[sel])
    expected = np.sqrt(
        np.mean(np.abs(((sc.robot.mass - t.mass) * 1j * w[sel] + sc.robot.damping) / Zd) ** 2)
    )
    assert rendering_error(ev, sc) == pytest.approx(expected, rel=1e-3)


def test_target_force_series_springs(lesson):
    # Lesson problem 1 with the physical sign: f = -K_d K_e / (K_d + K_e) x_d.
    assert target_force(lesson) == pytest.approx(-200 * 500 / 700 * 0.05)


def test_damping_ratio_counts_robot_damping_for_pd(lesson):
    z = damping_ratio(lesson, Architecture.IMPEDANCE)
    assert z == pytest.approx((2.0 + 30.0) / (2 * math.sqrt(5.0 * 200.0)))
    t = with_target(lesson, Architecture.IMPEDANCE, 200.0, 2.0, 1.0)
    assert damping_ratio(t, Architecture.IMPEDANCE) == pytest.approx(1.0)
    a = with_target(lesson, Architecture.ADMITTANCE, 200.0, 2.0, 1.0)
    assert a.target.damping == pytest.approx(2 * math.sqrt(2.0 * 200.0))


def test_omega_t_limit_uses_the_exact_euler_bound(lesson):
    from compliant.analysis.symbolic import euler_stability_limit

    sc = vary(lesson, control__admittance_discretization=Discretization.EULER)
    z = sc.target.zeta
    assert omega_t_limit(sc, Architecture.ADMITTANCE) == pytest.approx(
        min(0.2, 0.5 * euler_stability_limit(z))
    )


def test_flow_paths(lesson):
    assert decision_flow(lesson).nodes[-1] == "TUNE1"
    pos = vary(lesson, robot__interface="position")
    assert decision_flow(pos).nodes == ("START", "LOOP", "POS", "ENV2", "MIX", "TUNE3")
    known = vary(pos, environment__known=True)
    assert decision_flow(known).nodes[-2:] == ("ADM1", "TUNE2")


def test_steady_state_of_a_trajectory_uses_its_final_value():
    # The cobot example ramps x_d to 1 cm: closed form (series springs with the torque
    # loop's unit static gain and K_r = 0) against the simulator's final position.
    from compliant.analysis.steady import steady_state
    from compliant.io.scenario import load
    from tests.conftest import EXAMPLES

    sc = load(EXAMPLES / "cobot_surface.toml").replace(
        **{"force_sensor.noise_std": 0.0, "simulation.duration": 6.0}
    )
    ss = steady_state(sc, "impedance")
    K_d, K_e = sc.target.stiffness, sc.environment.stiffness
    assert ss.position == pytest.approx(K_d * 0.01 / (K_d + K_e), rel=1e-12)
    assert simulate(sc, "impedance").final_position == pytest.approx(ss.position, rel=1e-6)
    assert target_force(sc) == pytest.approx(-K_d * K_e / (K_d + K_e) * 0.01)


def test_stiffness_margin_is_the_first_instability_edge(lesson):
    # The robustness figure choose ranks by: the stiffness (as a multiple of the stiffest
    # expected) where the sampled loop first turns unstable; direct eigenvalues either side.
    from compliant.analysis.loops import closed_loop
    from compliant.models.batch import ParameterBatch

    sc = vary(
        lesson,
        environment__stiffness_range=(100.0, 1000.0),
        environment__damping_range=(10.0, 10.0),
    )
    ev = evaluate(sc, "admittance", simulate_runs=False, passivity=False)
    edge = ev.stiffness_margin * 1000.0
    assert 1.0 < ev.stiffness_margin < 1000.0

    def rho(k: float) -> float:
        cl = closed_loop(ParameterBatch(sc.replace(**{"environment.stiffness": k})), "admittance")
        return float(np.abs(np.linalg.eigvals(cl.A)).max())

    assert rho(edge * 0.999) < 1.0 < rho(edge * 1.001)


def test_hybrid_noise_gain_from_the_periodic_loop_matches_simulation(lesson):
    # Ott et al. (2010) two-phase loop: the variance is periodic; the RMS over the
    # period of the noise-driven actuator force (noisy run minus the noise-free one).
    sc = vary(
        lesson,
        force_sensor__noise_std=2.0,
        simulation__duration=30.0,
        control__hybrid_duty=0.5,
        control__hybrid_period=4,
        simulation__seed=5,
    )
    gain = noise_gain(sc, Architecture.HYBRID)
    assert gain is not None and gain > 0
    x_eq = simulate(vary(sc, force_sensor__noise_std=0.0), "hybrid").final_position
    start = vary(sc, simulation__initial_position=x_eq)
    noisy = simulate(start, "hybrid").u
    clean = simulate(vary(start, force_sensor__noise_std=0.0), "hybrid").u
    du = (noisy - clean)[len(noisy) // 3 :]
    assert np.sqrt(np.mean(du**2)) == pytest.approx(gain * 2.0, rel=0.05)
