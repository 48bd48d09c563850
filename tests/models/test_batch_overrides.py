"""Overrides of a :class:`ParameterBatch` are validated like scenario values.

Every override is checked at its extremes against the field's own bounds (the
message of :class:`~compliant.models.parameters.ParameterError` names field,
value and what is allowed); overrides that would change the loop's structure,
which the controllers and the simulator read from the scenario itself, are
refused instead of silently ignored.
"""

from __future__ import annotations

import numpy as np
import pytest

from compliant.models.batch import ParameterBatch
from compliant.models.parameters import ParameterError, Target
from compliant.simulate.engine import simulate_batch
from tests.conftest import vary


@pytest.mark.parametrize(
    ("key", "values", "match"),
    [
        ("robot.mass", [1.0, -1.0], r"robot.mass = -1.0: must be >= 1e-06 and <= 1e\+06"),
        ("environment.stiffness", [1.0, np.nan], r"environment.stiffness = nan: must be a finite"),
        (
            "target.damping",
            [1.0, 2e9],
            r"target.damping = 2000000000.0: must be >= 0 and <= 1e\+09",
        ),
        ("control.delay_steps", [0, 1, 2], r"control.delay_steps = 0: a whole-number parameter"),
        ("force_sensor.cutoff_hz", [0.0, 50.0], r"force_sensor.cutoff_hz = 0..50: crosses 0"),
        ("robot.torque_loop.bandwidth_hz", [10.0, 50.0], r"0 and > 0 differ in structure"),
        ("robot.velocity_limit", [0.1, 0.2], r"robot.velocity_limit is not set in the scenario"),
        ("control.hybrid_duty", [0.2, 0.4], r"control.hybrid_duty = 0.2..0.4: read from the scen"),
    ],
)
def test_bad_override_is_refused_with_its_field(lesson, key, values, match):
    sc = vary(lesson, control__hybrid_duty=0.2) if key == "control.hybrid_duty" else lesson
    with pytest.raises(ParameterError, match=match):
        ParameterBatch(sc, {key: np.array(values)})


def test_override_on_the_same_side_of_zero_is_batched(lesson):
    sc = vary(lesson, force_sensor__cutoff_hz=100.0)
    pb = ParameterBatch(sc, {"force_sensor.cutoff_hz": np.array([50.0, 200.0])})
    assert pb.shape == (2,)


def test_simulated_batch_refuses_what_the_simulator_reads_from_the_scenario(lesson):
    pb = ParameterBatch(lesson, {"reference.position": np.array([0.01, 0.05])})
    with pytest.raises(ParameterError, match=r"reference.position = 0.01..0.05: the simulator"):
        simulate_batch(pb, "impedance")


def test_damping_ratio_needs_a_target_stiffness():
    with pytest.raises(ParameterError, match=r"target.damping_ratio = 0.7: needs target.stiffness"):
        Target.from_damping_ratio(2.0, 0.0, 0.7)
    assert Target.from_damping_ratio(2.0, 200.0, 0.5).damping == pytest.approx(20.0)
