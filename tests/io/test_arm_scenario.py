"""The [arm] scenario section: keys of the contract, configurations, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from compliant.io.scenario import ScenarioError, arm_from_dict, load, load_any, load_arm
from compliant.models.parameters import Interface
from compliant.models.reduction import ArmScenario

READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def base(**arm):
    return {
        "name": "Panda pressing on a table",
        "arm": {"model": "panda", "configuration": READY, **arm},
        "contact": {"axis": "-z"},
        "environment": {"stiffness": 5000.0, "damping": 10.0, "position": 0.02},
        "target": {
            "stiffness": [500.0, 500.0, 500.0, 10.0, 10.0, 10.0],
            "damping": [44.7, 44.7, 44.7, 6.32, 6.32, 6.32],
        },
        "force_sensor": {"kind": "wrist"},
        "control": {"sample_time": 0.001},
        "reference": {"position": 0.03},
    }


def test_the_contract_example_reads(tmp_path):
    sc = arm_from_dict(base(frame="panda_hand_tcp", interface="torque", axes_frame="world"))
    assert isinstance(sc, ArmScenario)
    assert sc.arm.frame == "panda_hand_tcp" and sc.arm.n == 7
    assert sc.contact.axis == 2 and sc.contact.sign == -1 and sc.contact.name == "-z"
    assert sc.nullspace_stiffness == 0.5 and sc.nullspace_damping == pytest.approx(
        2 * math.sqrt(0.5)
    )
    assert sc.environment.position == 0.02 and sc.reference.position == 0.03
    assert sc.target.stiffness[3] == 10.0 and sc.target.mass is None
    assert sc.configurations.shape == (1, 7)
    p = tmp_path / "arm.toml"
    import tomli_w

    p.write_text(tomli_w.dumps(base()))
    assert isinstance(load_any(p), ArmScenario) and isinstance(load_arm(p), ArmScenario)
    with pytest.raises(
        ScenarioError, match=r"\[arm\]: an arm scenario, and this takes a 1-DOF scenario"
    ):
        load(p)


def test_configurations_random_and_csv(tmp_path):
    sc = arm_from_dict(base(configurations="random:50", seed=3))
    assert sc.configurations.shape == (50, 7)
    assert np.all(sc.configurations >= sc.arm.lower) and np.all(sc.configurations <= sc.arm.upper)
    again = arm_from_dict(base(configurations="random:50", seed=3))
    assert np.array_equal(sc.configurations, again.configurations)
    (tmp_path / "q.csv").write_text(
        "# q1..q7\n" + "\n".join(",".join(map(str, READY)) for _ in range(3))
    )
    sc = arm_from_dict(base(configurations="q.csv"), tmp_path)
    assert sc.configurations.shape == (3, 7) and sc.configuration_source == "q.csv"
    no_q = base(configurations="q.csv")
    del no_q["arm"]["configuration"]
    assert np.array_equal(arm_from_dict(no_q, tmp_path).configuration, READY)


def test_position_interface_with_joint_servo():
    sc = arm_from_dict(
        base(interface="position", joint_servo={"stiffness": 2000.0, "damping": [60.0] * 7})
    )
    assert sc.interface is Interface.POSITION
    assert sc.joint_servo is not None and np.all(sc.joint_servo.stiffness == 2000.0)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(robot={"mass": 1.0}), r"\[robot\]: an arm scenario has no \[robot\]"),
        (lambda d: d["arm"].update(urdf="x.urdf"), "exactly one of arm.model"),
        (lambda d: d["arm"].update(modle="panda"), r"arm.modle = 'panda': unknown key in \[arm\]"),
        (lambda d: d["contact"].update(axis="w"), "contact.axis = 'w': must be one of x, y, z"),
        (lambda d: d["contact"].update(locked=["z"]), "cannot hold the contact axis z"),
        (lambda d: d["contact"].update(lockd=["z"]), r"unknown key in \[contact\]"),
        (lambda d: d["arm"].update(configuration=[0.0] * 3), "needs 7"),
        (lambda d: d["arm"].update(configurations="random:0"), "'random:N' needs a whole number"),
        (lambda d: d["arm"].update(configurations="none.csv"), "no such file"),
        (lambda d: d["arm"].update(interface="position"), r"needs \[arm.joint_servo\]"),
        (lambda d: d["arm"].update(axes_frame="base"), "arm.axes_frame = 'base'"),
        (lambda d: d["target"].update(stiffness=[1.0, 2.0]), "an arm needs 6 values"),
        (lambda d: d["target"].update(damping_ratio=0.7), "exactly one of target.damping"),
        (lambda d: d["environment"].update(stiffness=-1.0), "environment.stiffness = -1.0"),
        (lambda d: d["arm"].update(nullspace_stiffness=-1.0), "arm.nullspace_stiffness = -1.0"),
        (
            lambda d: d.pop("contact"),
            r"\[contact\]: missing required section \(required keys: axis \(x, y, z, rx, ry or "
            r"rz, with an optional leading '-'",
        ),
        (lambda d: d["contact"].pop("axis"), r"contact.axis: missing required key \(x, y, z"),
        (
            lambda d: d["arm"].update(
                interface="position", joint_servo={"stiffness": [1.0, 2.0], "damping": 5.0}
            ),
            r"arm.joint_servo.stiffness = \[1.0, 2.0\]: needs one value or 7 \(one per arm "
            r"joint: panda_joint1,",
        ),
    ],
)
def test_bad_input_is_one_line_naming_the_field(edit, message):
    d = base()
    edit(d)
    with pytest.raises(ScenarioError, match=message) as e:
        arm_from_dict(d)
    assert "\n" not in str(e.value)
