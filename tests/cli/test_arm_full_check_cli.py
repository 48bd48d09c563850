"""The full arm check beside the per-axis reduction in `analyze` and `choose` (real entry point)."""

from __future__ import annotations

import pytest

from compliant.analysis.arm_loop import linearize
from compliant.io.scenario import load_any
from tests.cli.helpers import EXAMPLES, run, run_json


def test_analyze_shows_the_full_loop_beside_the_reduction():
    """The Panda wrist example: the full loop is unstable (as MuJoCo shows, tests/analysis), and its
    spectral radius sits beside the reduction's worst axis with their difference."""
    path = EXAMPLES / "arm_panda_wrist.toml"
    data = run_json("analyze", str(path))
    full = data["arm"]["full_loop"]["impedance"]
    assert full["feasible"] and full["stable"] is False
    assert full["spectral_radius"] == pytest.approx(
        linearize(load_any(path), "impedance").spectral_radius, rel=1e-9
    )
    worst = max(
        d["impedance"]["sampled"]["spectral_radius"]
        for d in data["axes"].values()
        if "impedance" in d and d["impedance"]["feasible"]
    )
    assert full["reduced_spectral_radius"] == pytest.approx(worst, rel=1e-12)
    assert full["reduction_error"] == pytest.approx(worst - full["spectral_radius"], rel=1e-9)
    assert data["arm"]["full_loop"]["admittance"]["feasible"] is False
    code, out, err = run("analyze", str(path))
    assert code == 0, err
    assert "full arm check (impedance, 7 joints" in out and "UNSTABLE" in out


def test_choose_has_a_full_arm_check_column():
    path = EXAMPLES / "arm_panda_surface.toml"
    data = run_json("choose", str(path))
    check = data["arm"]["full_arm_check"]["impedance"]
    assert check["feasible"] and check["stable"] is True
