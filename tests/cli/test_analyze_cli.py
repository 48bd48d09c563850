"""`compliant analyze` and `compliant lesson` through the real entry point."""

from __future__ import annotations

import json

import pytest

from tests.cli.helpers import EXAMPLES, edited, run, run_json


def _no_nan(text):
    def refuse(name):
        raise AssertionError(f"{name} in JSON output")

    return json.loads(text, parse_constant=refuse)


def test_json_fields_for_every_architecture():
    code, out, err = run("analyze", str(EXAMPLES / "lesson.toml"), "--json")
    assert code == 0, err
    data = _no_nan(out)
    assert set(data) == {"impedance", "admittance"}
    for d in data.values():
        assert d["feasible"] is True
        c, s, ss = d["continuous"], d["sampled"], d["steady_state"]
        assert {"poles", "stable", "passive"} <= set(c)
        assert {"eigenvalues", "spectral_radius", "stable", "passive", "required_damping"} <= set(s)
        assert {"position", "force", "stiffness"} <= set(ss)
        assert all(len(p) == 2 for p in c["poles"] + s["eigenvalues"])
        assert c["stable"] is True and s["stable"] is True
    imp = data["impedance"]
    assert imp["steady_state"]["position"] == pytest.approx(200 * 0.05 / 700, rel=1e-9)
    assert imp["steady_state"]["force"] < 0  # f_ext on the robot
    assert imp["sampled"]["required_damping"] == pytest.approx(200 * 0.001 / 2 + 30)
    assert imp["sampled"]["passivity"]["exact"] is True
    adm = data["admittance"]["sampled"]
    # Admittance reads the force sensor, whose reading holds D_r v: no damping suffices.
    assert adm["passive"] is False and adm["required_damping"] is None
    assert adm["passivity"]["witness"]["mean_power"] < 0


def test_infeasible_architecture_has_its_reason():
    data = run_json("analyze", str(EXAMPLES / "lesson_admittance.toml"))
    assert data["impedance"] == {"feasible": False, "reason": data["impedance"]["reason"]}
    assert "position" in data["impedance"]["reason"]
    assert data["admittance"]["continuous"]["stable"] is False


def test_hybrid_entry_when_configured(tmp_path):
    path = edited(tmp_path, "lesson.toml", {"control.hybrid_duty": 0.5})
    data = run_json("analyze", str(path))
    assert "hybrid" in data and "feasible" in data["hybrid"]


def test_pure_damper_target_prints_no_nan(tmp_path):
    path = edited(tmp_path, "lesson.toml", {"target.stiffness": 0.0})
    data = run_json("analyze", str(path))
    assert data["admittance"]["tuning"]["zeta"] is None


def test_table_plots_and_symbolic(tmp_path):
    target = tmp_path / "plots"
    code, out, err = run(
        "analyze", str(EXAMPLES / "lesson.toml"), "--plot", str(target), "--symbolic"
    )
    assert code == 0, err
    for word in (
        "impedance",
        "admittance",
        "Colgate-Schenkel",
        "omega_n T_s",
        "Routh-Hurwitz",
        "admittance_p_servo",
    ):
        assert word in out
    assert sorted(p.name for p in target.iterdir()) == ["bode.png", "poles.png"]
    for p in target.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args, fragment",
    [
        (("analyze", "missing.toml"), "cannot read scenario file"),
        (("analyze", "BAD", "--json", "--symbolic"), "--symbolic"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, args, fragment):
    args = tuple(str(EXAMPLES / "lesson.toml") if a == "BAD" else a for a in args)
    code, out, err = run(*args)
    assert code == 2 and out == ""
    assert err.startswith("error: ") and fragment in err
    assert len(err.strip().splitlines()) == 1


def test_bad_file_writes_no_plots(tmp_path):
    path = edited(tmp_path, "lesson.toml", {"target.masss": 2.0})
    code, out, err = run("analyze", str(path), "--plot", str(tmp_path / "plots"))
    assert code == 2 and "masss" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "plots").exists()


def test_lesson_command_text_and_json():
    code, out, err = run("lesson")
    assert code == 0, err
    for n in range(0, 6):
        assert f"Problem {n}" in out
    data = run_json("lesson")
    assert list(data) == [f"problem{n}" for n in range(0, 6)]
    assert all(p["agrees"] for p in data.values())
    assert data["problem1"]["verdict"] == "wrong"
    x = data["problem1"]["figures"][0]
    assert x["closed_form"] == pytest.approx(0.0142857, rel=1e-5)
