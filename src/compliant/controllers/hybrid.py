"""Hybrid impedance/admittance control (Ott, Mukherjee and Nakamura 2010).

Ott, Mukherjee and Nakamura, "Unified impedance and admittance control",
ICRA 2010: on a torque-controlled robot with a force sensor, the controller
alternates between the impedance law and the admittance law (whose software
position servo runs through the torque loop), both rendering the same target
``(M_d, D_d, K_d)``. In every period of ``N = control.hybrid_period`` samples
the first ``n = round(hybrid_duty * N)`` are admittance, the rest impedance.

Switching is bumpless: while impedance is active the admittance's virtual
state tracks the robot, ``x_c <- x_hat + u_imp / Kp``, ``v_c <- v_hat``: the
state for which the admittance's servo would output exactly the impedance
force, so the switch causes no force step and the inactive law adds no
dynamics of its own. With ``n = N`` the controller is exactly the
admittance controller, with ``n = 0`` exactly the impedance controller.

The loop is periodic: its exact stability is the spectral radius of the
monodromy matrix (the product of the per-sample maps over one period).

The *continuous* hybrid (ideal controller, no sampling) is the sampled hybrid's
limit as ``T_s -> 0`` (:func:`continuous_limit`): with at least one impedance
sample per period (``n < N``), the impedance law. Each impedance sample resets
the virtual state to the tracking state, for which the admittance's servo
outputs the impedance force; the admittance phase that follows lasts
``n T_s -> 0``, over which the virtual state, the robot and therefore the servo
force move by ``O(T_s)``, so the command tends to the impedance command at every
instant. With ``n = N`` there is no impedance sample and the limit is the
admittance law. (The sampled hybrid's dominant poles approach that limit as
``O(T_s)``: ``tests/controllers/test_hybrid_limit.py``.)
"""

from __future__ import annotations

import numpy as np

from compliant.controllers.admittance import OUTPUTS, admittance_law
from compliant.controllers.base import ControlArchitecture, Phase, register
from compliant.controllers.blocks import LinearBlock
from compliant.controllers.impedance import Impedance, impedance_gains
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import Architecture, Scenario

#: Both phases output these, so that they share one state and one output map shape.
HYBRID_OUTPUTS = (*OUTPUTS, "u_imp")

IMPEDANCE_PHASE, ADMITTANCE_PHASE = 0, 1


def schedule(period: int, admittance_samples: int) -> tuple[int, ...]:
    """Phase per sample of one period: ``n`` admittance samples, then impedance."""
    return (ADMITTANCE_PHASE,) * admittance_samples + (IMPEDANCE_PHASE,) * (
        period - admittance_samples
    )


def continuous_limit(scenario: Scenario) -> Architecture:
    """The law the sampled hybrid tends to as ``T_s -> 0`` (see the module notes).

    The impedance law while a period holds an impedance sample (``n < N``),
    the admittance law when every sample is admittance (``n = N``).
    """
    c = scenario.control
    if c.hybrid_admittance_samples >= c.hybrid_period:
        return Architecture.ADMITTANCE
    return Architecture.IMPEDANCE


def limit_sentence(scenario: Scenario) -> str:
    """One line naming the hybrid's continuous model: its ``T_s -> 0`` limit."""
    law = continuous_limit(scenario)
    why = (
        "every sample of the period is admittance"
        if law is Architecture.ADMITTANCE
        else "each impedance sample resets the admittance's virtual state to the robot, "
        "and the admittance phase, n T_s long, vanishes"
    )
    return f"T_s -> 0 limit of the sampled hybrid: the {law.value} law ({why})"


def _with_row(blk: LinearBlock, C_row: np.ndarray, D_row: np.ndarray) -> LinearBlock:
    S = np.broadcast_shapes(blk.batch_shape, C_row.shape[:-2], D_row.shape[:-2])
    C = np.concatenate(
        [
            np.broadcast_to(blk.C, S + blk.C.shape[-2:]),
            np.broadcast_to(C_row, S + C_row.shape[-2:]),
        ],
        -2,
    )
    D = np.concatenate(
        [
            np.broadcast_to(blk.D, S + blk.D.shape[-2:]),
            np.broadcast_to(D_row, S + D_row.shape[-2:]),
        ],
        -2,
    )
    return LinearBlock(
        np.broadcast_to(blk.A, S + blk.A.shape[-2:]).copy(),
        np.broadcast_to(blk.B, S + blk.B.shape[-2:]).copy(),
        C,
        D,
        blk.states,
        blk.inputs,
        HYBRID_OUTPUTS,
        blk.dt,
    )


@register
class Hybrid(ControlArchitecture):
    """Impedance and admittance alternating with duty cycle ``n / N``."""

    architecture = Architecture.HYBRID
    # Its impedance samples only track the robot (no state of their own); the
    # virtual dynamics are those of its admittance samples.
    own_dynamics_phase = ADMITTANCE_PHASE
    own_dynamics_samples = "admittance samples"

    def phases(
        self, pb: ParameterBatch, sample_time: np.ndarray | float | None
    ) -> tuple[tuple[Phase, ...], tuple[int, ...]]:
        adm = admittance_law(pb, sample_time)
        g = impedance_gains(pb)
        Kp_shape = np.shape(pb.get("robot.position_loop.stiffness"))
        S = np.broadcast_shapes(adm.batch_shape, g.shape[:-1], Kp_shape)
        adm = adm.broadcast(S)
        n_q = adm.A.shape[-1]
        gains = np.broadcast_to(g, S + (6,))
        # Admittance phase: the admittance law, u_imp unused (0).
        adm_phase = _with_row(adm, np.zeros(S + (1, n_q)), np.zeros(S + (1, 6)))
        # Impedance phase on the same state: the virtual state tracks the robot,
        # offset so that the admittance servo would output the impedance force.
        Kp = np.asarray(pb.get("robot.position_loop.stiffness"), float)
        offset = gains / np.asarray(Kp)[..., None]
        track = np.zeros(S + (n_q, 6))
        track[..., 0, :] = offset
        track[..., 0, 0] += 1.0  # x_c <- x_hat + u_imp / Kp
        track[..., 1, 1] = 1.0  # v_c <- v_hat
        track[..., 2:, :] = adm.B[..., 2:, :]  # Tustin's stored inputs keep updating
        D_imp = np.zeros(S + (len(OUTPUTS), 6))
        D_imp[..., 0, :] = offset
        D_imp[..., 0, 0] += 1.0
        D_imp[..., 2, 0] = 1.0
        D_imp[..., 1, 1] = D_imp[..., 3, 1] = 1.0
        imp = LinearBlock(
            np.zeros(S + (n_q, n_q)),
            track,
            np.zeros(S + (len(OUTPUTS), n_q)),
            D_imp,
            adm.states,
            adm.inputs,
            OUTPUTS,
            adm.dt,
        )
        imp_phase = _with_row(imp, np.zeros(S + (1, n_q)), gains[..., None, :])
        Kv = np.asarray(pb.get("robot.position_loop.damping"), float)
        SE = np.broadcast_shapes(S, Kp.shape, Kv.shape)
        E_adm = np.zeros(SE + (1, 5))
        vc = 1.0 if pb.scenario.robot.position_loop.velocity_command else 0.0
        E_adm[..., 0, 0], E_adm[..., 0, 1] = Kp, vc * Kv
        E_adm[..., 0, 2], E_adm[..., 0, 3] = -Kp, -Kv
        E_imp = np.zeros(SE + (1, 5))
        E_imp[..., 0, 4] = 1.0
        ctl = pb.scenario.control
        if sample_time is None:
            # The T_s -> 0 limit (module notes), not an average of the two laws.
            if continuous_limit(pb.scenario) is Architecture.IMPEDANCE:
                return Impedance().phases(pb, None)
            return (Phase(adm_phase, E_adm, 1, 1, 0, 0),), (0,)
        sched = schedule(ctl.hybrid_period, ctl.hybrid_admittance_samples)
        return (
            Phase(imp_phase, E_imp),
            Phase(
                adm_phase,
                E_adm,
                clip_output=1,
                clip_state=1,
                clip_position_output=0,
                clip_position_state=0,
            ),
        ), sched
