"""Workspace maps: the batched per-axis loop against the 1-DOF analysis of each configuration."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from compliant.analysis.summary import analyze
from compliant.analysis.workspace import workspace
from compliant.io.scenario import load_arm
from compliant.models.arm import AXES, random_configurations
from compliant.models.reduction import axis_scenario, reduce_scenario
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def wrist():
    sc = load_arm(EXAMPLES / "arm_panda_wrist.toml")
    q = random_configurations(sc.arm, 40, seed=7)
    q[0] = sc.configuration  # the ready pose: unstable about rz at K = 50
    sc = replace(sc, configurations=q)
    return sc, workspace(sc, axes=("z", "rz"))


def _sampled(one):
    s = analyze(one).to_dict()["impedance"]["sampled"]
    return s["stable"], s["spectral_radius"]


def test_stability_and_radius_equal_the_1dof_analysis_per_configuration(wrist):
    sc, w = wrist
    red = reduce_scenario(sc)
    for m in w.maps:
        a = AXES.index(m.axis)
        for j in (0, 1, 2, 3, int(m.failing()[0]) if m.failing().size else 4):
            one = axis_scenario(sc, red, j, a)
            stable, radius = _sampled(one)
            assert m.stable[j] == stable
            assert m.radius[j] == pytest.approx(radius, rel=1e-9)
    rz = next(m for m in w.maps if m.axis == "rz")
    assert not rz.stable[0]  # the wrist: D T / I = 2.1 at the ready pose
    assert 0 < rz.failing().size < 40


def test_stiffness_limit_is_the_edge_within_its_tolerance(wrist):
    sc, w = wrist
    red = reduce_scenario(sc)
    z = next(m for m in w.maps if m.axis == "z")
    for j in (0, 5, 9):
        one = axis_scenario(sc, red, j, 2)
        k = z.stiffness_limit[j]
        assert np.isfinite(k)
        below = one.replace(**{"environment.stiffness": 0.98 * k})
        above = one.replace(**{"environment.stiffness": 1.02 * k})
        assert _sampled(below)[0] and not _sampled(above)[0]


def test_damping_for_stability_is_the_edge(wrist):
    sc, w = wrist
    red = reduce_scenario(sc)
    rz = next(m for m in w.maps if m.axis == "rz")
    j = int(rz.failing()[0])
    d = rz.damping_for_stability[j]
    one = axis_scenario(sc, red, j, 5)
    assert _sampled(one.replace(**{"robot.damping": 1.02 * d}))[0]
    assert not _sampled(one.replace(**{"robot.damping": 0.98 * d}))[0]
    assert np.all(rz.damping_for_stability[rz.stable] == 0.0)


def test_to_dict_names_the_failing_configurations(wrist):
    _, w = wrist
    d = w.to_dict()
    rz = d["axes"]["rz"]["impedance"]
    assert rz["unstable_count"] == len(next(m for m in w.maps if m.axis == "rz").failing())
    assert 0 in rz["unstable"]
    assert d["configurations"]["count"] == 40
