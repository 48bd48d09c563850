"""`compliant sweep` and `compliant limits` through the real entry point."""

from __future__ import annotations

import numpy as np
import pytest

from compliant.analysis.limits import limits as find_limits
from compliant.analysis.maps import parse_axis, stability_map
from compliant.io.scenario import load
from tests.cli.helpers import EXAMPLES, edited, run, run_json

LESSON = str(EXAMPLES / "lesson.toml")


def test_sweep_json_2d_shapes_and_values_match_the_library():
    out = run_json(
        "sweep",
        LESSON,
        "--architecture",
        "admittance",
        "--x",
        "environment.stiffness=1e2:1e6:9:log",
        "--y",
        "control.sample_time=1e-4:2e-3:4",
    )
    assert out["x"]["key"] == "environment.stiffness" and len(out["x"]["values"]) == 9
    assert out["y"]["key"] == "control.sample_time" and len(out["y"]["values"]) == 4
    stable = np.array(out["stable"])
    rho = np.array(out["spectral_radius"])
    assert stable.shape == (4, 9) and rho.shape == (4, 9)
    assert np.array(out["passive"]).shape == (4, 9)
    sc = load(LESSON)
    m = stability_map(
        sc,
        "admittance",
        parse_axis("environment.stiffness=1e2:1e6:9:log", sc),
        parse_axis("control.sample_time=1e-4:2e-3:4", sc),
        passive=False,
    )
    np.testing.assert_array_equal(stable, m.stable)
    np.testing.assert_allclose(rho, m.spectral_radius, rtol=1e-12)
    assert "max_real_part" not in out


def test_sweep_continuous_reports_max_real_part_and_1d_shapes():
    out = run_json(
        "sweep",
        LESSON,
        "--architecture",
        "impedance",
        "--time",
        "continuous",
        "--x",
        "target.stiffness=10:1e4:7:log",
    )
    assert out["y"] is None and out["time"] == "continuous"
    assert len(out["max_real_part"]) == 7 and len(out["stable"]) == 7
    assert "spectral_radius" not in out
    assert all(v < 0 for v in out["max_real_part"]) and all(out["stable"])


def test_sweep_writes_png_and_csv_only(tmp_path):
    code, text, err = run(
        "sweep",
        LESSON,
        "--architecture",
        "impedance",
        "--x",
        "target.stiffness=10:1e4:5:log",
        "--y",
        "control.delay_steps=0:2:3",
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["map.csv", "map.png"]
    lines = (tmp_path / "o" / "map.csv").read_text().splitlines()
    assert lines[0] == ("target.stiffness,control.delay_steps,stable,passive,spectral_radius")
    assert len(lines) == 1 + 15
    assert "stable" in text and "wrote map.png and map.csv" in text


def test_sweep_simulate_reports_verdicts_per_point():
    out = run_json(
        "sweep",
        LESSON,
        "--architecture",
        "impedance",
        "--simulate",
        "--x",
        "target.stiffness=50:2e5:3:log",
        "--y",
        "robot.damping=0:2:2",
    )
    for key in ("stable", "diverged", "peak_force", "final_force"):
        assert np.array(out[key], dtype=object).shape == (2, 3)
    assert out["stable"][1][0] is True and out["diverged"][1][0] is False
    # the stiffest wall without physical damping diverges (K T/2 > b + B does not hold)
    assert out["stable"][0][2] is False


def test_z_width_preset_draws_and_reports_colgate_schenkel(tmp_path):
    path = edited(
        tmp_path, "lesson.toml", {"environment.stiffness": 0.0, "environment.damping": 0.0}
    )
    out = run_json(
        "sweep",
        str(path),
        "--preset",
        "z-width",
        "--x",
        "target.stiffness=0:8000:17",
        "--y",
        "target.damping=0:4:9",
    )
    assert out["architecture"] == "impedance"
    K = np.array(out["x"]["values"])
    B = np.array(out["y"]["values"])[:, None]
    margin = 2.0 - (K * 1e-3 / 2 + B)  # lesson: b = 2 N s/m, T = 1 ms
    passive = np.array(out["passive"])
    clear = np.abs(margin) > 1e-9
    np.testing.assert_array_equal(passive[clear], (margin > 0)[clear])
    assert "Colgate-Schenkel" in out["passivity_method"]
    code, _, err = run(
        "sweep",
        str(path),
        "--preset",
        "z-width",
        "--x",
        "target.stiffness=0:8000:9",
        "--y",
        "target.damping=0:4:5",
        "--out",
        str(tmp_path / "z"),
    )
    assert code == 0, err
    assert (tmp_path / "z" / "map.png").exists()


def test_limits_json_intervals_match_the_library():
    out = run_json(
        "limits",
        LESSON,
        "--architecture",
        "admittance",
        "--param",
        "environment.stiffness",
        "--range",
        "10:1e6",
    )
    res = find_limits(load(LESSON), "admittance", "environment.stiffness", 10.0, 1e6)
    assert out["stable_intervals"] == [list(i) for i in res.stable_intervals]
    assert out["passive_intervals"] == [list(i) for i in res.passive_intervals]
    assert out["range"] == [10.0, 1e6] and out["rtol"] == 1e-6
    ((lo, hi),) = out["stable_intervals"]
    assert lo == 10.0 and 3e4 < hi < 4e4


def test_limits_table():
    code, text, err = run(
        "limits",
        LESSON,
        "--architecture",
        "impedance",
        "--param",
        "target.stiffness",
        "--no-passive",
    )
    assert code == 0, err
    assert "stable" in text and "relative 1e-06" in text


BAD = [
    (
        ["sweep", LESSON, "--architecture", "admittance", "--x", "environment.stifness=1:2:3"],
        "--x environment.stifness: unknown parameter environment.stifness; numeric keys in "
        "environment:",
    ),
    (
        ["sweep", LESSON, "--architecture", "admittance", "--x", "environment.stiffness=1:2"],
        "--x 'environment.stiffness=1:2': malformed axis; expected dotted.key=start:stop:count",
    ),
    (
        ["sweep", LESSON, "--architecture", "admittance", "--x", "robot.interface=0:1:2"],
        "--x robot.interface = <Interface.TORQUE: 'torque'>: structural (Interface), not a number",
    ),
    (
        ["sweep", LESSON, "--architecture", "admittance", "--x", "environment.stiffness=1:2:1"],
        "count = 1: must be 2..100000",
    ),
    (
        ["sweep", LESSON, "--architecture", "admittance", "--x", "environment.stiffness=0:2:3:log"],
        "a log axis needs start > 0 and stop > 0",
    ),
    (
        ["sweep", LESSON, "--architecture", "admittance", "--x", "control.delay_steps=0:3:3"],
        "control.delay_steps is an integer",
    ),
    (["sweep", LESSON, "--architecture", "admittance"], "--x: required"),
    (["sweep", LESSON, "--x", "environment.stiffness=1:2:3"], "--architecture: required"),
    (
        ["sweep", LESSON, "--architecture", "admitance", "--x", "environment.stiffness=1:2:3"],
        "--architecture 'admitance': must be one of",
    ),
    (
        [
            "sweep",
            LESSON,
            "--architecture",
            "admittance",
            "--x",
            "environment.stiffness=1:2:3",
            "--time",
            "discrete",
        ],
        "--time 'discrete': must be one of sampled, continuous",
    ),
    (
        [
            "sweep",
            LESSON,
            "--architecture",
            "admittance",
            "--x",
            "environment.stiffness=1:2:3",
            "--y",
            "environment.stiffness=1:5:3",
        ],
        "--y environment.stiffness=1:5:3: must be a different key",
    ),
    (
        [
            "sweep",
            LESSON,
            "--architecture",
            "admittance",
            "--x",
            "environment.stiffness=1:2:3",
            "--simulate",
            "--time",
            "continuous",
        ],
        "--simulate runs the sampled-data simulator",
    ),
    (["sweep", LESSON, "--preset", "z-wdth"], "--preset 'z-wdth': must be one of z-width"),
    (
        [
            "limits",
            LESSON,
            "--architecture",
            "admittance",
            "--param",
            "environment.stiffness",
            "--range",
            "1e2",
        ],
        "--range '1e2': expected LO:HI",
    ),
    (
        [
            "limits",
            LESSON,
            "--architecture",
            "admittance",
            "--param",
            "environment.stiffness",
            "--range",
            "5:1",
        ],
        "--range '5:1': need LO < HI",
    ),
    (
        ["limits", LESSON, "--architecture", "admittance", "--param", "robot.stiffness"],
        "--param robot.stiffness = 0.0: no default range around it; give --range LO:HI",
    ),
    (
        ["limits", LESSON, "--architecture", "admittance", "--param", "control.force_feedback"],
        "--param control.force_feedback = False: structural (bool)",
    ),
    (
        [
            "limits",
            LESSON,
            "--architecture",
            "admittance",
            "--param",
            "target.mass",
            "--range",
            "-1:2",
        ],
        "target.mass = -1.0: must be >= 1e-06",
    ),
]


@pytest.mark.parametrize("args,message", BAD)
def test_bad_input_one_line_exit_2(tmp_path, args, message):
    code, out, err = run(*args, "--out", str(tmp_path / "o")) if args[0] == "sweep" else run(*args)
    assert code == 2, (out, err)
    assert err.startswith("error: ") and message in err, err
    assert err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_interrupt_leaves_nothing_behind(tmp_path, monkeypatch):
    import compliant.analysis.maps as maps

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(maps, "stability_map", interrupted)
    code, out, err = run(
        "sweep",
        LESSON,
        "--architecture",
        "admittance",
        "--x",
        "environment.stiffness=1:2:3",
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 130 and "interrupted" in err
    assert not (tmp_path / "o").exists()


def test_simulated_sweep_over_tiny_noise_keeps_the_noise_free_verdict(tmp_path):
    # The stiff admittance without its passivity controller bounces in a limit cycle:
    # `simulate` says not stable. A simulated sweep over noise_std = 0..1e-9 must say
    # the same at its noise-free point (noise elsewhere in the batch changes nothing).
    f = edited(
        tmp_path,
        "stiff_admittance_pc.toml",
        {"control.passivity_controller": False, "simulation.duration": 2.0},
    )
    single = run_json("simulate", str(f), "--architecture", "admittance")
    out = run_json(
        "sweep", str(f), "--architecture", "admittance", "--simulate",
        "--x", "force_sensor.noise_std=0:1e-9:3",
    )  # fmt: skip
    assert single["admittance"]["stable"] is False
    assert out["x"]["values"][0] == 0.0
    assert out["stable"][0] is False


@pytest.mark.parametrize("arch", ["impedance", "admittance"])
def test_sweep_continuous_verdict_is_analyzes_at_the_documented_bounds(tmp_path, arch):
    # A 1 ug robot in contact with up to 1e9 N s/m: poles ~1e15 apart, the slow one
    # near -7e-7 1/s. A tolerance relative to the fastest pole called every point
    # unstable (its rounding, ~0.1 1/s, hides the slow pole's sign); each point's
    # verdict and largest real part must be analyze's, and for impedance the
    # cancellation-free slow root of M s^2 + (D_r + D_d + D_e) s + (K_d + K_e).
    from compliant.analysis.summary import analyze_architecture

    path = edited(tmp_path, "lesson.toml", {"robot.mass": 1e-6})
    axis = "environment.damping=1e7:1e9:3:log"
    out = run_json("sweep", str(path), "--architecture", arch, "--time", "continuous", "--x", axis)
    sc = load(str(path))
    for d, stable, top in zip(out["x"]["values"], out["stable"], out["max_real_part"], strict=True):
        a = analyze_architecture(sc.replace(**{"environment.damping": d}), arch).continuous
        assert stable is a.stable is True
        assert top == pytest.approx(a.max_real_part, rel=1e-9)
        if arch == "impedance":
            D = sc.robot.damping + sc.target.damping + d
            K = sc.target.stiffness + sc.environment.stiffness
            slow = -2 * K / (D + np.sqrt(D * D - 4 * sc.robot.mass * K))
            assert top == pytest.approx(slow, rel=1e-9)
