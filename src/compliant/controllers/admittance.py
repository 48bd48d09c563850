"""Admittance control: measured force in, motion command out.

Two laws (``control.admittance_spring``), both driven by the (filtered)
measured force ``f_hat`` (physics.md section 1):

- ``virtual`` (the textbook law): the virtual mass-spring-damper on the
  commanded motion ``x_c``,

      M_d (a_c - a_d) + D_d (v_c - v_d) + K_d (x_c - x_d) = f_hat,

  state ``(x_c, v_c)``, starting at rest at the robot's position.
- ``measured`` (what ros2_controllers' ``admittance_controller`` runs,
  ``admittance_rule_impl.hpp``, ``AdmittanceRule::calculate_admittance_rule``):
  an offset ``(p_a, v_a)`` from the reference, starting at zero, with the
  spring on the *measured* position and the damper on the offset velocity,

      M_d a_a + D_d v_a + K_d (x_hat - x_d) = f_hat,

  and the command ``x_c = x_d + p_a``, ``v_c = v_d + v_a``
  (``AdmittanceRule::update``: position = reference + joint_pos, velocity =
  reference velocity + joint_vel). ros2's ``joint_damping`` ``b`` (per joint,
  ``a -= b v``) is, on one axis whose joint is the axis, the damping
  ``D_d = M_d b``; the export writes it that way (``compliant.io.export``).

The state ``(x_c, v_c)`` or the command is tracked by the servo
``u = Kp (x_c - x) + Kv (v_c - v)`` (``v_c`` replaced by 0 when
``robot.position_loop.velocity_command = false``, a position-only command
interface): on position hardware that servo is the hardware's own
(continuous, part of the plant); on torque hardware it runs in software at
``T_s`` on the sampled ``x`` and the velocity estimate, and its output goes
through the torque loop.

Sampled forms (``control.admittance_discretization``), at sample ``k`` with
the force ``f_hat[k]`` held over the coming sample:

- ``exact``: ZOH, ``z[k+1] = Phi z[k] + Gamma r[k]``; the command is ``z[k+1]``
  (integrate over the coming sample, then command).
- ``euler``: forward (explicit) Euler ``z[k+1] = z[k] + T_s (A z[k] + B r[k])``,
  stable only while ``omega_n T_s < 2 zeta`` for ``zeta <= 1`` and
  ``omega_n T_s < 2 (zeta - sqrt(zeta**2 - 1))`` for ``zeta > 1``.
- ``semi-implicit-euler``: ``v += T_s a; x += T_s v``, the command is the
  updated state (what the lesson's printed Python loop does, and what
  ros2_controllers' admittance controller does: ``joint_vel += joint_acc * dt;
  joint_pos += joint_vel * dt``, then the command).
- ``tustin``: trapezoidal rule through ``r[k-1]`` and ``r[k]``; the command is
  ``z[k]`` (the bilinear transfer function, with direct feedthrough).

ros2_controllers' law is therefore ``measured`` with ``semi-implicit-euler``
(tested against an independent implementation of its update in
``tests/controllers/test_ros2_admittance.py``).
"""

from __future__ import annotations

import numpy as np

from compliant.controllers.base import ControlArchitecture, Phase, register
from compliant.controllers.blocks import ESTIMATES, LinearBlock
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import (
    AdmittanceSpring,
    Architecture,
    Discretization,
    Interface,
)
from compliant.models.plant import zoh_discretize

#: Law outputs: the virtual state, then the estimates the software servo needs.
OUTPUTS = ("x_c", "v_c", "x_hat", "v_hat")
#: Columns of ESTIMATES that drive the virtual dynamics, per spring.
DRIVE = {
    AdmittanceSpring.VIRTUAL: (2, 3, 4, 5),  # f_hat, x_d, v_d, a_d
    AdmittanceSpring.MEASURED: (0, 2, 3),  # x_hat, f_hat, x_d
}
#: Law states per spring (their initial values: simulate.engine._initial_state).
STATES = {AdmittanceSpring.VIRTUAL: ("x_c", "v_c"), AdmittanceSpring.MEASURED: ("p_a", "v_a")}


def virtual_dynamics(
    pb: ParameterBatch, spring: AdmittanceSpring = AdmittanceSpring.VIRTUAL
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(A_a, B_a)`` of the virtual system on ``ESTIMATES`` inputs.

    ``virtual``: state ``(x_c, v_c)``; ``measured``: the offset ``(p_a, v_a)``,
    whose spring force ``-K_d (x_hat - x_d)`` is an input, not a state feedback.
    """
    M_d, D_d, K_d = (
        np.asarray(pb.get(f"target.{k}"), float) for k in ("mass", "damping", "stiffness")
    )
    S = np.broadcast_shapes(M_d.shape, D_d.shape, K_d.shape)
    A = np.zeros(S + (2, 2))
    B = np.zeros(S + (2, 6))
    A[..., 0, 1] = 1.0
    A[..., 1, 1] = -D_d / M_d
    B[..., 1, 2] = 1.0 / M_d
    B[..., 1, 3] = K_d / M_d
    if spring is AdmittanceSpring.MEASURED:
        # admittance_rule_impl.hpp, calculate_admittance_rule (lines 251-280 at
        # 033cc03d): X = FK(q_measured) - FK(q_reference), X_dot = admittance
        # velocity, X_ddot = M^-1 (F - D X_dot - K X).
        B[..., 1, 0] = -K_d / M_d
        return A, B
    A[..., 1, 0] = -K_d / M_d
    B[..., 1, 4] = D_d / M_d
    B[..., 1, 5] = 1.0
    return A, B


def discretize_virtual(
    A: np.ndarray, B: np.ndarray, T: np.ndarray | float, method: Discretization
) -> tuple[np.ndarray, np.ndarray]:
    """One-step map ``z[k+1] = Phi z[k] + Gamma r[k]`` for the step-ahead methods."""
    T = np.asarray(T, float)[..., None, None]
    eye = np.eye(2)
    if method is Discretization.EXACT:
        return zoh_discretize(A, B, T[..., 0, 0])
    if method is Discretization.EULER:
        return eye + T * A, T * B
    if method is Discretization.SEMI_IMPLICIT_EULER:
        # v+ = v + T (A1 z + B1 r);  x+ = x + T v+.
        Phi = np.empty(np.broadcast_shapes(A.shape, T.shape))
        Gam = np.empty(np.broadcast_shapes(B.shape, T.shape))
        Phi[..., 1, :] = eye[1] + T[..., 0] * A[..., 1, :]
        Phi[..., 0, :] = eye[0] + T[..., 0] * Phi[..., 1, :]
        Gam[..., 1, :] = T[..., 0] * B[..., 1, :]
        Gam[..., 0, :] = T[..., 0] * Gam[..., 1, :]
        return Phi, Gam
    raise ValueError(f"{method} is not a step-ahead discretization")


def admittance_law(pb: ParameterBatch, sample_time: np.ndarray | float | None) -> LinearBlock:
    """The admittance law as a block ``ESTIMATES -> OUTPUTS``.

    The outputs ``x_c, v_c`` are the commanded motion: the virtual state, or
    (``measured`` spring) the reference plus the offset state.
    """
    spring = pb.scenario.control.admittance_spring
    A, B = virtual_dynamics(pb, spring)
    S = (
        A.shape[:-2]
        if sample_time is None
        else np.broadcast_shapes(A.shape[:-2], np.shape(sample_time))
    )
    A, B = np.broadcast_to(A, S + (2, 2)), np.broadcast_to(B, S + (2, 6))
    # Outputs x_hat, v_hat pass through; with the measured spring the reference
    # adds to the offset (AdmittanceRule::update, lines 207-216 at 033cc03d).
    passthrough = np.zeros(S + (2, 6))
    passthrough[..., 0, 0] = 1.0
    passthrough[..., 1, 1] = 1.0
    reference = np.zeros(S + (2, 6))
    if spring is AdmittanceSpring.MEASURED:
        reference[..., 0, 3] = 1.0
        reference[..., 1, 4] = 1.0
    states = STATES[spring]
    method = pb.scenario.control.admittance_discretization
    if sample_time is None:
        C = np.concatenate([np.broadcast_to(np.eye(2), S + (2, 2)), np.zeros(S + (2, 2))], -2)
        D = np.concatenate([reference, passthrough], -2)
        return LinearBlock(A.copy(), B.copy(), C, D, states, ESTIMATES, OUTPUTS)
    dt = float(np.max(sample_time))
    if method is Discretization.TUSTIN:
        drive = DRIVE[spring]
        T = np.asarray(sample_time, float)[..., None, None]
        inv = np.linalg.inv(np.eye(2) - 0.5 * T * A)
        M1 = inv @ (np.eye(2) + 0.5 * T * A)
        M2 = 0.5 * T * (inv @ B)
        sel = np.zeros((len(drive), 6))
        sel[np.arange(len(drive)), drive] = 1.0
        n = 2 + len(drive)
        Aq = np.zeros(S + (n, n))
        Aq[..., :2, :2] = M1
        Aq[..., :2, 2:] = M2[..., list(drive)]
        Bq = np.concatenate([M2, np.broadcast_to(sel, S + (len(drive), 6))], -2)
        C = np.concatenate([Aq[..., :2, :], np.zeros(S + (2, n))], -2)
        D = np.concatenate([M2 + reference, passthrough], -2)
        prev = tuple(f"{ESTIMATES[j]}_prev" for j in drive)
        return LinearBlock(Aq, Bq, C, D, states + prev, ESTIMATES, OUTPUTS, dt)
    Phi, Gam = discretize_virtual(A, B, sample_time, method)
    C = np.concatenate([Phi, np.zeros(S + (2, 2))], -2)
    D = np.concatenate([Gam + reference, passthrough], -2)
    return LinearBlock(Phi.copy(), Gam.copy(), C, D, states, ESTIMATES, OUTPUTS, dt)


def servo_map(pb: ParameterBatch, shape: tuple[int, ...]) -> np.ndarray:
    """``E`` from OUTPUTS to the command: software servo (torque) or ``(x_c, v_c)``."""
    # Without a velocity command interface the servo never sees v_c
    # (admittance_controller.cpp, write_state_to_hardware: each command is
    # written only where that interface is claimed).
    vc = 1.0 if pb.scenario.robot.position_loop.velocity_command else 0.0
    if pb.scenario.robot.interface is Interface.POSITION:
        E = np.zeros(shape + (2, 4))
        E[..., 0, 0] = 1.0
        E[..., 1, 1] = vc
        return E
    Kp = np.asarray(pb.get("robot.position_loop.stiffness"), float)
    Kv = np.asarray(pb.get("robot.position_loop.damping"), float)
    S = np.broadcast_shapes(shape, Kp.shape, Kv.shape)
    E = np.zeros(S + (1, 4))
    E[..., 0, 0], E[..., 0, 1], E[..., 0, 2], E[..., 0, 3] = Kp, vc * Kv, -Kp, -Kv
    return E


@register
class Admittance(ControlArchitecture):
    """Admittance control with the chosen discretization and servo."""

    architecture = Architecture.ADMITTANCE

    def phases(
        self, pb: ParameterBatch, sample_time: np.ndarray | float | None
    ) -> tuple[tuple[Phase, ...], tuple[int, ...]]:
        law = admittance_law(pb, sample_time)
        # The velocity limit clips the commanded motion (x_c, v_c), the outputs 0 and 1,
        # and moves the states 0 and 1 with them: the commanded motion itself for the
        # virtual spring, the offset from the reference for the measured (ros2) one
        # (whose rule, AdmittanceRule, has no limit of its own).
        phase = Phase(
            law,
            servo_map(pb, law.batch_shape),
            clip_output=1,
            clip_state=1,
            clip_position_output=0,
            clip_position_state=0,
        )
        return (phase,), (0,)
