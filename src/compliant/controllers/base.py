"""What every architecture hands to the simulator and to the analysis.

A controller is sensing followed by one or more *phases* that share one state
vector (one phase for impedance and admittance; the hybrid alternates two on a
fixed schedule). Each phase is a linear law ``q[k+1] = A q[k] + B m[k]``,
``y[k] = C q[k] + D m[k]`` on the measurements ``m`` (see
:data:`~compliant.controllers.blocks.MEASUREMENTS`), a static output map
``w = E y`` to the hardware command, and two named nonlinear blocks the
simulator applies and the linear analysis omits: the velocity limit of the
commanded motion (the commanded velocity ``v_c`` clipped to the limit and the
commanded position ``x_c`` moved by at most limit x ``T_s`` per sample, the
states they come from moved by what the clips took off) and the command force limit
(torque hardware). Delay is timing, not law: the command
computed at sample ``k`` acts over ``[t_{k+d}, t_{k+d+1})``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from compliant.controllers.blocks import LinearBlock, series
from compliant.controllers.sensing import sensing_block
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import Architecture, Interface, VelocityEstimate


@dataclass(frozen=True)
class Phase:
    """One control law on the shared state, with its map to the command.

    Attributes
    ----------
    law : LinearBlock
        Inputs :data:`ESTIMATES`; outputs named per law.
    output_map : ndarray, shape ``S + (n_w, n_y)``
        ``E`` in ``w = E y``.
    clip_output : int or None
        Index in ``y`` of the commanded velocity ``v_c`` that the velocity limit
        clips to ``+-limit``.
    clip_state : int or None
        Index of the state ``v_c`` comes from: the output is that state after the
        update plus an offset (zero for the virtual spring, ``v_d`` for the
        measured one), and the clip moves the state by what it took off.
    clip_position_output : int or None
        Index in ``y`` of the commanded position ``x_c``: the velocity limit keeps it
        within limit x ``T_s`` of the previous command.
    clip_position_state : int or None
        Index of the state ``x_c`` comes from (as ``clip_state``; offset ``x_d``
        for the measured spring).
    """

    law: LinearBlock
    output_map: np.ndarray
    clip_output: int | None = None
    clip_state: int | None = None
    clip_position_output: int | None = None
    clip_position_state: int | None = None


@dataclass(frozen=True)
class Controller:
    """Sensing plus phases on a schedule; sampled (``dt`` set) or continuous."""

    architecture: Architecture
    sensing: LinearBlock
    phases: tuple[Phase, ...]
    schedule: tuple[int, ...]
    commands: tuple[str, ...]
    command_limit: np.ndarray | float
    velocity_limit: np.ndarray | float
    delay_steps: int
    sampled: bool

    def composed(self, phase: int = 0) -> LinearBlock:
        """Sensing then law of ``phase``: measurements in, law outputs out."""
        return series(self.sensing, self.phases[phase].law)

    def command_block(self, phase: int = 0) -> LinearBlock:
        """The linear controller ``m -> w`` of one phase (limits omitted)."""
        blk = self.composed(phase)
        E = self.phases[phase].output_map
        return LinearBlock(
            blk.A, blk.B, E @ blk.C, E @ blk.D, blk.states, blk.inputs, self.commands, blk.dt
        )

    @property
    def states(self) -> tuple[str, ...]:
        return self.sensing.states + self.phases[0].law.states


class ControlArchitecture(ABC):
    """An interaction-control architecture: builds its controller for a batch."""

    architecture: Architecture
    #: The phase whose law matrix is the law's own dynamics, and the samples it runs
    #: in (``analyze``'s "sampled law's own poles").
    own_dynamics_phase: int = 0
    own_dynamics_samples: str = "every sample"

    @abstractmethod
    def phases(
        self, pb: ParameterBatch, sample_time: np.ndarray | float | None
    ) -> tuple[tuple[Phase, ...], tuple[int, ...]]:
        """The law phases and their schedule (continuous when ``sample_time`` is None)."""

    def controller(self, pb: ParameterBatch, sampled: bool = True) -> Controller:
        """The controller of this architecture for the scenario batch ``pb``."""
        sc = pb.scenario
        T = pb.get("control.sample_time") if sampled else None
        cutoff = pb.get("force_sensor.cutoff_hz")
        sensing = sensing_block(
            difference=sc.control.velocity_estimate is VelocityEstimate.DIFFERENCE,
            filtered=sc.force_sensor.cutoff_hz > 0.0,
            omega_c=2.0 * np.pi * np.asarray(cutoff, float),
            sample_time=T,
        )
        phases, schedule = self.phases(pb, T)
        torque = sc.robot.interface is Interface.TORQUE
        return Controller(
            architecture=self.architecture,
            sensing=sensing,
            phases=phases,
            schedule=schedule,
            commands=("u_cmd",) if torque else ("x_c", "v_c"),
            command_limit=pb.get("robot.force_limit") if torque else np.inf,
            velocity_limit=pb.get("robot.velocity_limit"),
            delay_steps=sc.control.delay_steps if sampled else 0,
            sampled=sampled,
        )


_REGISTRY: dict[Architecture, ControlArchitecture] = {}


def register(cls: type[ControlArchitecture]) -> type[ControlArchitecture]:
    _REGISTRY[cls.architecture] = cls()
    return cls


def architecture(a: Architecture | str) -> ControlArchitecture:
    """The architecture object for an enum member or its name."""
    from compliant.controllers import admittance, hybrid, impedance  # noqa: F401  (registers)

    return _REGISTRY[Architecture(a)]
