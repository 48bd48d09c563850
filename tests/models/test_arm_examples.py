"""The arm examples' claims (docs/arms.md, README): what the tool predicts on each."""

from __future__ import annotations

import pytest

from compliant.analysis.summary import analyze
from compliant.io.scenario import load_arm
from compliant.models.reduction import ArmTarget, axis_scenarios
from tests.conftest import EXAMPLES


def _rz(sc):
    one = axis_scenarios(sc)["rz"]
    return analyze(one).to_dict()["impedance"]["sampled"]


def test_panda_wrist_at_50_is_unstable_and_at_10_stable():
    sc = load_arm(EXAMPLES / "arm_panda_wrist.toml")
    assert sc.target.stiffness[5] == 50.0
    hot = _rz(sc)
    assert not hot["stable"] and hot["spectral_radius"] == pytest.approx(1.035, abs=5e-4)
    from dataclasses import replace

    cool = replace(
        sc,
        target=ArmTarget(stiffness=(200.0,) * 3 + (10.0,) * 3, damping=(28.28,) * 3 + (6.32,) * 3),
    )
    ok = _rz(cool)
    assert ok["stable"] and ok["spectral_radius"] == pytest.approx(0.998, abs=5e-4)


def test_every_arm_example_reads_and_reduces():
    for name in ("arm_panda_surface.toml", "arm_panda_wrist.toml", "arm_ur5_hand_guiding.toml"):
        sc = load_arm(EXAMPLES / name)
        axes = axis_scenarios(sc)
        assert all(not isinstance(v, str) for v in axes.values()), name
