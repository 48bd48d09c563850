"""An independent model of ros2_controllers' admittance controller on one axis.

Written from the source (ros-controls/ros2_controllers, ``admittance_controller``),
read at these commits:

- ``include/admittance_controller/admittance_rule_impl.hpp`` (033cc03d):
  ``AdmittanceRule::reset`` (lines 81-116), ``apply_parameters_update``
  (lines 118-137), ``update`` (lines 164-219), ``calculate_admittance_rule``
  (lines 221-305), ``process_wrench_measurements`` (lines 307-333);
- ``src/admittance_controller.cpp`` (015decf2): ``update_and_write_commands``
  (read state and wrench, ``admittance_->update``, ``write_state_to_hardware``
  in the same cycle), ``write_state_to_hardware`` (each command written only
  where its interface is claimed), ``on_activate`` (reference = current state);
- ros-controls/control_toolbox ``include/control_toolbox/filters.hpp``:
  ``exponentialSmoothing(raw, last, alpha) = alpha * raw + (1 - alpha) * last``;
- ``src/admittance_controller_parameters.yaml``: ``joint_damping`` default 5,
  ``ft_sensor.filter_coefficient`` default 0.05.

One selected axis whose joint is that axis (unit Jacobian, identity rotations,
no gravity term), so the Cartesian and joint quantities coincide. The robot
is a mass with a continuous PD servo on the commanded position and velocity,
integrated exactly (``scipy.linalg.expm``) with the command held over the
period; contact runs integrate the unilateral environment with SciPy's
exact per-mode transitions, each
switch located by root finding. Nothing here imports ``compliant``: the tests
compare this model with the package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass
class Ros2AxisRule:
    """``AdmittanceRule`` reduced to one axis.

    Parameters are the controller's own: ``admittance.mass``,
    ``admittance.damping_ratio``, ``admittance.stiffness``,
    ``admittance.joint_damping``, ``ft_sensor.filter_coefficient``.
    """

    mass: float
    damping_ratio: float
    stiffness: float
    joint_damping: float = 5.0
    filter_coefficient: float = 0.05
    # reset(): wrench_world_.setZero() (line 109); AdmittanceState(num_joints)
    # zero-initialises joint_pos, joint_vel and admittance_velocity (line 103).
    wrench: float = 0.0
    joint_pos: float = 0.0
    joint_vel: float = 0.0
    admittance_velocity: float = 0.0

    @property
    def damping(self) -> float:
        # apply_parameters_update, lines 133-135:
        # damping[i] = damping_ratio[i] * 2 * sqrt(mass[i] * stiffness[i])
        return self.damping_ratio * 2.0 * math.sqrt(self.mass * self.stiffness)

    def update(
        self, current_pos: float, measured_force: float, ref_pos: float, ref_vel: float, dt: float
    ) -> tuple[float, float]:
        """One controller period: returns the commanded position and velocity."""
        # process_wrench_measurements, lines 327-332: exponential smoothing of the
        # (gravity-compensated) wrench, no sign change.
        a = self.filter_coefficient
        self.wrench = a * measured_force + (1.0 - a) * self.wrench
        # calculate_admittance_rule, lines 251-257: X = FK(current) - FK(reference).
        X = current_pos - ref_pos
        # line 265: X_dot = admittance_velocity (from joint_vel of the last period).
        X_dot = self.admittance_velocity
        # lines 278-280: X_ddot = mass_inv .* (F_base - D * X_dot - K * X).
        acc = (self.wrench - self.damping * X_dot - self.stiffness * X) / self.mass
        # lines 285-290: joint_acc -= joint_damping * joint_vel.
        acc -= self.joint_damping * self.joint_vel
        # lines 292-294: semi-implicit Euler in joint space.
        self.joint_vel += acc * dt
        self.joint_pos += self.joint_vel * dt
        # lines 296-299: admittance velocity from the new joint velocity.
        self.admittance_velocity = self.joint_vel
        # update, lines 207-216: desired = reference + admittance offset.
        return ref_pos + self.joint_pos, ref_vel + self.joint_vel


@dataclass(frozen=True)
class Servoed:
    """Robot axis ``M_r a + D_r v = Kp (x_c - x) + Kv (v_c - v) + f_ext``."""

    M_r: float
    D_r: float
    Kp: float
    Kv: float
    velocity_command: bool = True

    def servo_inputs(self, x_c: float, v_c: float) -> tuple[float, float]:
        # write_state_to_hardware: the velocity is written only when the velocity
        # command interface is claimed; a position-only servo tracks v_c = 0.
        return x_c, (v_c if self.velocity_command else 0.0)


def linear_step_matrix(robot: Servoed, K_e: np.ndarray | float, D_e: float, T: float) -> np.ndarray:
    """Exact map of ``[x, v, x_c, v_c]`` over one period in linear contact at x_e = 0.

    ``K_e`` may be an array: the result is then a stack ``K_e.shape + (4, 4)``.
    """
    K_e = np.asarray(K_e, float)
    M = np.zeros(K_e.shape + (4, 4))
    M[..., 0, 1] = 1.0
    M[..., 1, 0] = -(robot.Kp + K_e) / robot.M_r
    M[..., 1, 1] = -(robot.Kv + robot.D_r + D_e) / robot.M_r
    M[..., 1, 2] = robot.Kp / robot.M_r
    M[..., 1, 3] = robot.Kv / robot.M_r
    return expm(M * T)


def one_period_map(
    robot: Servoed,
    rule_params: dict[str, float],
    K_e: float,
    D_e: float,
    T: float,
    step: np.ndarray | None = None,
    delay: int = 0,
) -> np.ndarray:
    """The loop's one-period map on ``[x, v, wrench, joint_pos, joint_vel, queue]``.

    Linear contact ``f = -K_e x - D_e v`` (surface and reference at 0): the
    loop is linear, so each column is one period from a unit state. ``step``:
    :func:`linear_step_matrix` when already computed. ``delay``: whole periods
    between the controller's write and the servo applying it (the hardware's
    latency); ``queue`` holds the ``delay`` commands ``(x_c, v_c)`` in flight,
    newest first.
    """
    E = linear_step_matrix(robot, K_e, D_e, T) if step is None else step
    n = 5 + 2 * delay
    cols = []
    for i in range(n):
        s = np.zeros(n)
        s[i] = 1.0
        rule = Ros2AxisRule(
            **rule_params, wrench=s[2], joint_pos=s[3], joint_vel=s[4], admittance_velocity=s[4]
        )
        x, v = s[0], s[1]
        command = list(robot.servo_inputs(*rule.update(x, -K_e * x - D_e * v, 0.0, 0.0, T)))
        queue = list(s[5:])
        applied = queue[-2:] if delay else command
        x1, v1, _, _ = E @ np.array([x, v, *applied])
        cols.append(
            [x1, v1, rule.wrench, rule.joint_pos, rule.joint_vel, *(command + queue)[: 2 * delay]]
        )
    return np.array(cols).T


def spectral_radius(
    robot: Servoed,
    rule_params: dict[str, float],
    K_e: float,
    D_e: float,
    T: float,
    step: np.ndarray | None = None,
    delay: int = 0,
) -> float:
    A = one_period_map(robot, rule_params, K_e, D_e, T, step, delay)
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def stability_edges(
    robot: Servoed,
    rule_params: dict[str, float],
    D_e: float,
    T: float,
    lo: float,
    hi: float,
    scan: int = 161,
    rtol: float = 1e-9,
) -> list[float]:
    """Values of ``K_e`` in ``[lo, hi]`` where the spectral radius crosses 1.

    A geometric scan, then bisection of each bracket to ``rtol``.
    """
    ks = np.geomspace(lo, hi, scan)
    steps = linear_step_matrix(robot, ks, D_e, T)
    rho = np.array(
        [spectral_radius(robot, rule_params, k, D_e, T, E) for k, E in zip(ks, steps, strict=True)]
    )
    edges = []
    for i in np.nonzero(np.diff(rho < 1.0))[0]:
        a, b = ks[i], ks[i + 1]
        sa = rho[i] < 1.0
        while b - a > rtol * b:
            m = math.sqrt(a * b)
            if (spectral_radius(robot, rule_params, m, D_e, T) < 1.0) == sa:
                a = m
            else:
                b = m
        edges.append(math.sqrt(a * b))
    return edges


def _mode_matrix(robot: Servoed, K_e: float, D_e: float, x_e: float, contact: bool) -> np.ndarray:
    """Generator of ``[x, v, x_c, v_c, 1]`` with the command held, free or in contact."""
    M = np.zeros((5, 5))
    ke, de = (K_e, D_e) if contact else (0.0, 0.0)
    M[0, 1] = 1.0
    M[1, 0] = -(robot.Kp + ke) / robot.M_r
    M[1, 1] = -(robot.Kv + robot.D_r + de) / robot.M_r
    M[1, 2] = robot.Kp / robot.M_r
    M[1, 3] = robot.Kv / robot.M_r
    M[1, 4] = ke * x_e / robot.M_r
    return M


def contact_run(
    robot: Servoed,
    rule: Ros2AxisRule,
    K_e: float,
    D_e: float,
    x_e: float,
    T: float,
    reference: np.ndarray,
    x0: float,
    substeps: int = 64,
) -> np.ndarray:
    """Positions at the samples of a run against the unilateral surface at ``x_e``.

    ``reference`` is ``(n, 2)``: the reference position and velocity at each
    sample (``JointTrajectoryPoint`` positions and velocities). The surface
    pushes only: ``f = -max(0, K_e (x - x_e) + D_e v)`` while ``x > x_e``.
    Between samples each contact mode is integrated exactly; a mode change is
    bracketed on a grid of ``substeps`` points per period and located by
    ``scipy.optimize.brentq``.
    """
    from scipy.optimize import brentq

    gen = {c: _mode_matrix(robot, K_e, D_e, x_e, c) for c in (False, True)}
    h = T / substeps
    sub = {c: expm(gen[c] * h) for c in (False, True)}

    def pushing(z: np.ndarray) -> float:
        """Positive while the surface pushes (contact mode holds)."""
        return min(z[0] - x_e, K_e * (z[0] - x_e) + D_e * z[1])

    def force(x: float, v: float) -> float:
        if x <= x_e:
            return 0.0
        return -max(0.0, K_e * (x - x_e) + D_e * v)

    n = len(reference)
    xs = np.empty(n)
    z = np.array([x0, 0.0, 0.0, 0.0, 1.0])
    for k in range(n):
        xs[k] = z[0]
        z[2], z[3] = robot.servo_inputs(
            *rule.update(z[0], force(z[0], z[1]), reference[k, 0], reference[k, 1], T)
        )
        t = 0.0
        contact = pushing(z) > 0.0
        while t < T:
            m = max(1, math.ceil((T - t) / h - 1e-9))
            hh = (T - t) / m
            step = sub[contact] if m == substeps else expm(gen[contact] * hh)
            for _ in range(m):
                z1 = step @ z
                if (pushing(z1) > 0.0) != contact:
                    z0, c0 = z, contact

                    def g(tau: float, z0: np.ndarray = z0, c0: bool = c0) -> float:
                        return pushing(expm(gen[c0] * tau) @ z0)

                    tau = brentq(g, 0.0, hh, xtol=1e-15, rtol=1e-15)
                    z = expm(gen[c0] * tau) @ z0
                    t += tau
                    contact = not c0
                    break
                z = z1
                t += hh
            else:
                t = T
    return xs
