"""compliant's ``measured``-spring admittance law against ros2_controllers' update.

The reference is :mod:`tests.controllers.ros2_reference`, written from the
ros2_controllers source (file, function and lines cited there) without
importing the package. compliant's law with ``control.admittance_spring =
"measured"`` and ``semi-implicit-euler`` must have the same stability edges
over ``K_e`` (the reference's exact one-period map, to 1e-4 relative) and the
same contact runs (to 1e-6 m), with and without the velocity command.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from compliant.analysis.limits import limits
from compliant.analysis.loops import closed_loop
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import (
    AdmittanceSpring,
    Control,
    Discretization,
    Environment,
    ForceSensor,
    Interface,
    PositionLoop,
    Reference,
    Robot,
    Scenario,
    Simulation,
    Target,
)
from tests.cli.helpers import run
from tests.controllers.ros2_reference import (
    Ros2AxisRule,
    Servoed,
    contact_run,
    one_period_map,
    stability_edges,
)

#: (M_d, K_d, zeta, T_s, Kv, force cutoff Hz): each has an edge below 1e6 N/m, with
#: and without the velocity command.
SETS = [
    (2.0, 200.0, 1.0, 1e-3, 1414.0, 0.0),
    (1.0, 500.0, 0.7, 2e-3, 1414.0, 20.0),
    (0.5, 100.0, 1.0, 1e-3, 500.0, 0.0),
    (1.0, 50.0, 1.0, 5e-3, 1414.0, 10.0),
]
M_R, D_R, K_P, D_E = 5.0, 2.0, 1.0e5, 5.0


def scenario(
    M_d: float,
    K_d: float,
    zeta: float,
    T: float,
    Kv: float,
    fc: float,
    velocity_command: bool,
    **kw: object,
) -> Scenario:
    return Scenario(
        robot=Robot(
            mass=M_R,
            damping=D_R,
            interface=Interface.POSITION,
            position_loop=PositionLoop(K_P, Kv, velocity_command),
        ),
        environment=Environment(stiffness=1e4, damping=D_E, position=kw.get("x_e", 0.0)),  # type: ignore[arg-type]
        target=Target.from_damping_ratio(M_d, K_d, zeta),
        force_sensor=ForceSensor(cutoff_hz=fc),
        control=Control(
            sample_time=T,
            admittance_discretization=Discretization.SEMI_IMPLICIT_EULER,
            admittance_spring=AdmittanceSpring.MEASURED,
        ),
        reference=kw.get("reference", Reference(0.0)),  # type: ignore[arg-type]
        simulation=kw.get("simulation", Simulation()),  # type: ignore[arg-type]
    )


def rule_params(M_d: float, K_d: float, zeta: float, T: float, fc: float) -> dict[str, float]:
    # The ros2 side runs the numbers an export writes: joint_damping 0 (the
    # tuned law has no extra damping) and the filter coefficient whose pole is
    # that of the scenario's low-pass, 1 - alpha = exp(-2 pi f_c T_s).
    alpha = 1.0 if fc == 0.0 else 1.0 - math.exp(-2.0 * math.pi * fc * T)
    return dict(
        mass=M_d, damping_ratio=zeta, stiffness=K_d, joint_damping=0.0, filter_coefficient=alpha
    )


@pytest.mark.parametrize("velocity_command", [True, False])
@pytest.mark.parametrize("params", SETS)
def test_stability_edges_equal_the_ros2_one_period_map(params, velocity_command):
    M_d, K_d, zeta, T, Kv, fc = params
    sc = scenario(*params, velocity_command)
    lo, hi = 1.0, 1.0e6
    ours = [
        e.value
        for e in limits(
            sc, "admittance", "environment.stiffness", lo, hi, passive=False, rtol=1e-9
        ).stable_edges
    ]
    robot = Servoed(M_R, D_R, K_P, Kv, velocity_command)
    theirs = stability_edges(robot, rule_params(M_d, K_d, zeta, T, fc), D_E, T, lo, hi)
    assert theirs, "each parameter set has an edge in the range"
    assert len(ours) == len(theirs)
    np.testing.assert_allclose(ours, theirs, rtol=1e-4)


def test_closed_loop_eigenvalues_equal_the_ros2_map():
    """Beyond the edges: the spectra agree (compliant adds the difference state's 0)."""
    params = SETS[1]
    M_d, K_d, zeta, T, Kv, fc = params
    for vc in (True, False):
        sc = scenario(*params, vc)
        for K_e in (3e2, 4e3, 2e5):
            pb = ParameterBatch(sc.replace(**{"environment.stiffness": K_e}))
            ours = np.linalg.eigvals(closed_loop(pb, "admittance").A)
            ref = np.linalg.eigvals(
                one_period_map(
                    Servoed(M_R, D_R, K_P, Kv, vc), rule_params(M_d, K_d, zeta, T, fc), K_e, D_E, T
                )
            )
            ours = ours[np.abs(ours) > 1e-12]
            assert len(ours) == len(ref[np.abs(ref) > 1e-12])
            gap = np.abs(ours[:, None] - ref[None, :]).min(axis=1)
            assert gap.max() < 1e-8, (K_e, vc, gap)


def _reference_samples(sc: Scenario, n: int, T: float) -> np.ndarray:
    """Reference position and velocity at the samples (piecewise linear)."""
    t = np.arange(n) * T
    traj = sc.reference.trajectory
    if traj is None:
        return np.column_stack([np.full(n, sc.reference.position), np.zeros(n)])
    tp, xp = np.array(traj).T
    x = np.interp(t, tp, xp)
    v = np.zeros(n)
    for i in range(len(tp) - 1):
        inside = (t >= tp[i]) & (t < tp[i + 1])
        v[inside] = (xp[i + 1] - xp[i]) / (tp[i + 1] - tp[i])
    return np.column_stack([x, v])


@pytest.mark.parametrize("velocity_command", [True, False])
@pytest.mark.parametrize(
    "reference",
    [Reference(0.03), Reference(trajectory=((0.0, 0.0), (0.4, 0.03), (0.8, 0.02)))],
    ids=["step", "trajectory"],
)
def test_contact_runs_agree_with_compliant_simulate(tmp_path, reference, velocity_command):
    import tomli_w

    from compliant.io.scenario import to_dict

    params = (2.0, 200.0, 1.0, 1e-3, 1414.0, 20.0)
    M_d, K_d, zeta, T, Kv, fc = params
    x_e, K_e = 0.01, 2e4
    sc = scenario(
        *params,
        velocity_command,
        x_e=x_e,
        reference=reference,
        simulation=Simulation(duration=1.0),
    ).replace(**{"environment.stiffness": K_e})
    path = tmp_path / "ros2.toml"
    path.write_bytes(tomli_w.dumps(to_dict(sc)).encode())
    code, _, err = run(
        "simulate", str(path), "--architecture", "admittance", "--out", str(tmp_path)
    )
    assert code == 0, err
    table = np.loadtxt(tmp_path / "admittance.csv", delimiter=",", skiprows=1)
    ours = table[:, 1]
    refs = _reference_samples(sc, len(ours), T)
    rule = Ros2AxisRule(**rule_params(M_d, K_d, zeta, T, fc))
    theirs = contact_run(
        Servoed(M_R, D_R, K_P, Kv, velocity_command), rule, K_e, D_E, x_e, T, refs, 0.0
    )
    assert table[:, 7].any(), "the run makes contact"
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-6)


def test_limits_command_gives_the_ros2_edge(tmp_path):
    """`compliant limits` (edges to 1e-6) on the measured law: the reference's edge."""
    import json

    import tomli_w

    from compliant.io.scenario import to_dict

    params = SETS[0]
    M_d, K_d, zeta, T, Kv, fc = params
    path = tmp_path / "ros2.toml"
    path.write_bytes(tomli_w.dumps(to_dict(scenario(*params, False))).encode())
    code, out, err = run(
        "limits",
        str(path),
        "--architecture",
        "admittance",
        "--param",
        "environment.stiffness",
        "--range",
        "1:1e6",
        "--no-passive",
        "--json",
    )
    assert code == 0, err
    edges = [e["value"] for e in json.loads(out)["stable_edges"]]
    theirs = stability_edges(
        Servoed(M_R, D_R, K_P, Kv, False), rule_params(M_d, K_d, zeta, T, fc), D_E, T, 1.0, 1e6
    )
    np.testing.assert_allclose(edges, theirs, rtol=1e-5)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            {"control.admittance_spring": "measure"},
            "control.admittance_spring = 'measure': input should be 'virtual' or 'measured'",
        ),
        (
            {"robot.position_loop.velocity_command": 1},
            "robot.position_loop.velocity_command = 1: input should be a valid boolean",
        ),
        (
            {"control.admittance_spring": "measured", "control.hybrid_duty": 0.5},
            "hybrid control needs control.admittance_spring = 'virtual'",
        ),
    ],
)
def test_bad_keys_are_one_line(tmp_path, edit, message):
    from tests.cli.helpers import edited

    path = edited(tmp_path, "lesson.toml", edit)
    code, out, err = run("simulate", str(path), "--architecture", "hybrid", "--json")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert message in err


def test_analyze_reports_the_measured_law_poles(tmp_path):
    """Semi-implicit Euler of the offset law: v+ = (1 - T D/M) v + ..., p+ = p + T v+,
    the spring entering through the measured position: poles 1 and 1 - T D/M."""
    import json

    import tomli_w

    from compliant.io.scenario import to_dict

    sc = scenario(*SETS[1], True)
    path = tmp_path / "ros2.toml"
    path.write_bytes(tomli_w.dumps(to_dict(sc)).encode())
    code, out, err = run("analyze", str(path), "--json")
    assert code == 0, err
    tu = json.loads(out)["admittance"]["tuning"]
    assert tu["spring"] == "measured" and tu["discretization"] == "semi-implicit-euler"
    poles = sorted(complex(*z).real for z in tu["law_poles"])
    T, t = sc.control.sample_time, sc.target
    np.testing.assert_allclose(poles, sorted([1.0, 1.0 - T * t.damping / t.mass]), rtol=1e-12)
