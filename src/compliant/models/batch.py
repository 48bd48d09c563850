"""A scenario with some numeric fields replaced by arrays: one batch of variants.

Grids (maps, Monte Carlo) evaluate every variant of a batch with the same
stacked-matrix code. ``ParameterBatch.get("environment.stiffness")`` returns the
scenario's float or the override array; all overrides broadcast to one shape.
Structural fields (integers, enums, flags) cannot vary inside one batch: group
variants by them instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from compliant.models.parameters import ParameterError, Scenario

#: Numeric fields whose value changes only matrices, not the structure, as long
#: as the value stays on the same side of zero (see ``STRUCTURAL_ZERO``).
STRUCTURAL_ZERO = ("robot.torque_loop.bandwidth_hz", "force_sensor.cutoff_hz")


def scenario_value(scenario: Scenario, key: str) -> Any:
    """The value of a dotted key, e.g. ``"target.mass"``."""
    obj: Any = scenario
    for part in key.split("."):
        if part not in getattr(obj, "__dataclass_fields__", ()):
            raise ParameterError(f"{key}: unknown parameter")
        obj = getattr(obj, part)
    return obj


#: Float fields that the controllers read from the scenario itself (the hybrid
#: schedule): they cannot vary inside one batch.
READ_FROM_SCENARIO = frozenset({"control.hybrid_duty"})
#: Further fields the simulator reads from the scenario itself (the run's length,
#: sample time and reference): a simulated batch cannot vary them.
SIMULATION_READS = frozenset({"control.sample_time", "simulation.duration", "reference.position"})


def _check_override(scenario: Scenario, key: str, base: Any, values: np.ndarray) -> None:
    """Validate an override array like a scenario value; refuse what cannot be batched."""
    if values.size == 0:
        return
    if isinstance(base, int):
        raise ParameterError(
            f"{key} = {base!r}: a whole-number parameter changes the loop's structure and "
            f"cannot vary inside one batch; run each value separately"
        )
    if base is None:
        raise ParameterError(
            f"{key} is not set in the scenario (none): set it there to vary it in a batch"
        )
    lo, hi = float(np.min(values)), float(np.max(values))
    if not (np.isfinite(lo) and np.isfinite(hi)):
        bad = values[~np.isfinite(values)].flat[0]
        raise ParameterError(f"{key} = {float(bad)!r}: must be a finite number")
    for v in (lo, hi):
        scenario.replace(**{key: v})  # raises the field's own message
    if key in STRUCTURAL_ZERO and (lo > 0.0) != (hi > 0.0):
        raise ParameterError(
            f"{key} = {lo:g}..{hi:g}: crosses 0, which adds or removes a state; "
            f"values 0 and > 0 cannot share one batch (group them)"
        )
    if key in STRUCTURAL_ZERO and (hi > 0.0) != (float(base) > 0.0):
        raise ParameterError(
            f"{key} = {hi:g} in a batch of a scenario with {key} = {base:g}: "
            f"0 and > 0 differ in structure; set the scenario's value on the same side of 0"
        )
    if key in READ_FROM_SCENARIO and (lo != float(base) or hi != float(base)):
        raise ParameterError(
            f"{key} = {lo:g}..{hi:g}: read from the scenario itself (it is {base:g}), "
            f"so it cannot vary inside one batch; run each value separately"
        )


@dataclass(frozen=True)
class ParameterBatch:
    """The scenario plus array overrides of float fields (already validated)."""

    scenario: Scenario
    overrides: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key, value in self.overrides.items():
            base = scenario_value(self.scenario, key)
            if isinstance(base, bool) or not isinstance(base, (int, float)) and base is not None:
                raise ParameterError(f"{key}: not a numeric parameter, cannot be batched")
            _check_override(self.scenario, key, base, np.asarray(value, float))
        np.broadcast_shapes(*(np.shape(a) for a in self.overrides.values()))

    @property
    def shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(*(np.shape(a) for a in self.overrides.values()))

    def check_simulated(self) -> None:
        """Refuse overrides the simulator would not see (:data:`SIMULATION_READS`)."""
        for key in SIMULATION_READS & self.overrides.keys():
            v = np.asarray(self.overrides[key], float)
            base = float(scenario_value(self.scenario, key))
            if v.size and (float(v.min()) != base or float(v.max()) != base):
                raise ParameterError(
                    f"{key} = {float(v.min()):g}..{float(v.max()):g}: the simulator reads it "
                    f"from the scenario ({base:g}), so one simulated batch cannot vary it; "
                    f"run each value separately"
                )

    def get(self, key: str) -> Any:
        """Float from the scenario, or the override array."""
        if key in self.overrides:
            return np.asarray(self.overrides[key], float)
        value = scenario_value(self.scenario, key)
        return np.inf if value is None and key.endswith("_limit") else value
