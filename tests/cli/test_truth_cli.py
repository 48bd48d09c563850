"""Extreme accepted values through the real entry point: a correct result or one line.

Each refusal is exit code 2 with one line naming the field, its value and what
is allowed, and no traceback.
"""

from __future__ import annotations

import pytest

from tests.cli.helpers import edited, run, run_json


def refused(code: int, out: str, err: str, *needles: str) -> None:
    text = (out + err).strip()
    assert code == 2, text
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    for n in needles:
        assert n in text, text


def test_delay_beyond_the_judged_run_is_refused(tmp_path):
    f = edited(tmp_path, "lesson.toml", {"control.delay_steps": 1000, "simulation.duration": 0.5})
    refused(*run("simulate", str(f)), "control.delay_steps = 1000", "allowed")


def test_plant_too_fast_for_the_substeps_is_refused(tmp_path):
    f = edited(
        tmp_path,
        "lesson.toml",
        {"robot.mass": 1e-6, "environment.stiffness": 1e12, "control.sample_time": 0.1},
    )
    refused(*run("simulate", str(f)), "control.sample_time = 0.1", "allowed")


def test_reversed_sweep_axis_is_refused(tmp_path):
    f = str(edited(tmp_path, "lesson.toml"))
    code, out, err = run(
        "sweep", f, "--architecture", "impedance", "--x", "environment.stiffness=1e4:1e2:5"
    )
    refused(code, out, err, "start must be below stop")


def test_damping_ratio_without_stiffness_is_refused(tmp_path):
    f = edited(
        tmp_path,
        "lesson.toml",
        {"target.stiffness": 0.0, "target.damping_ratio": 0.7},
        drop=("target.damping",),
    )
    refused(*run("analyze", str(f)), "target.damping_ratio = 0.7", "target.stiffness > 0")


def test_analyze_at_the_damping_bound_says_stable(tmp_path):
    # Poles -2e8 and -7e-7 (closed form in tests/analysis/test_extremes.py).
    f = edited(tmp_path, "lesson.toml", {"environment.damping": 1e9})
    out = run_json("analyze", str(f))
    cont = out["impedance"]["continuous"]
    assert cont["stable"] is True
    assert cont["dominant"]["pole"][0] == pytest.approx(-700 / (1e9 + 32), rel=1e-6)


def test_zero_stiffness_range_has_no_margin_of_the_stiffest(tmp_path):
    f = edited(tmp_path, "lesson.toml", {"environment.stiffness_range": [0.0, 0.0]})
    code, out, err = run("choose", str(f))
    assert code == 0, err
    assert "x the stiffest expected" not in out
