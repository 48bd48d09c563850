"""Stability maps: axes, the compiled fast path against ``np.linalg.eigvals(closed_loop(...).A)``.

References checked here:

- the fast path (compiled ZOH, loop assembly, EISPACK-style QR) against
  LAPACK's ``dgeev`` on the very matrices :func:`closed_loop` builds, point by
  point, over random grids of every structural option;
- :func:`compliant.models.plant.expm` against ``scipy.linalg.expm`` and, where
  they differ most, against a 50-digit ``mpmath.expm``;
- the map's passive region against Colgate and Schenkel (1997): a PD virtual
  wall ``K + B (1 - z^-1)/T`` on a mass with physical damping ``b`` is passive
  iff ``b > K T / 2 + B``;
- the map's stable region against the exact stability boundary of the same
  virtual wall (see ``tests/analysis/test_limits.py`` for its derivation);
- ``T_s -> 0``: ``ln(rho) / T_s`` tends to the continuous loop's largest real part.
"""

from __future__ import annotations

import zlib

import mpmath
import numpy as np
import pytest
import scipy.linalg

from compliant.analysis import fastlinalg
from compliant.analysis.loops import closed_loop
from compliant.analysis.maps import (
    RADIUS_TOL,
    LoopExtremes,
    evaluate_grid,
    loop_extremes,
    make_axis,
    numeric_keys,
    parse_axis,
    stability_map,
    z_width_axes,
)
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import (
    Control,
    Discretization,
    Environment,
    Interface,
    ParameterError,
    Reference,
    Robot,
    Scenario,
    Target,
    VelocityEstimate,
)
from compliant.models.plant import expm

# ------------------------------------------------------------------ axes


def test_parse_log_linear_and_integer_axes(lesson):
    a = parse_axis("environment.stiffness=1e2:1e7:6:log", lesson)
    assert a.key == "environment.stiffness" and a.log and not a.integer
    np.testing.assert_allclose(a.values, [1e2, 1e3, 1e4, 1e5, 1e6, 1e7], rtol=1e-12)
    b = parse_axis("control.sample_time=1e-4:1e-2:3", lesson)
    np.testing.assert_allclose(b.values, [1e-4, 0.00505, 1e-2])
    d = parse_axis("control.delay_steps=0:4:5", lesson)
    assert d.integer and d.scenario_value(3) == 3 and isinstance(d.scenario_value(3), int)


def test_every_numeric_key_is_sweepable(lesson):
    keys = numeric_keys(lesson)
    for k in (
        "environment.stiffness",
        "control.sample_time",
        "control.delay_steps",
        "robot.torque_loop.bandwidth_hz",
        "robot.force_limit",
        "target.mass",
    ):
        assert k in keys
    assert keys["control.delay_steps"] == "int" and keys["robot.force_limit"] == "optional"
    for k in ("robot.interface", "control.force_feedback", "name", "environment.known"):
        assert k not in keys


BAD_AXES = [
    (
        "environment.stifness=1:2:3",
        r"unknown parameter environment.stifness; numeric keys in "
        r"environment: environment.damping, environment.position",
    ),
    ("enviro.stiffness=1:2:3", r"unknown parameter enviro.stiffness; keys start with one of"),
    ("environment.stiffness", r"malformed axis; expected dotted.key=start:stop:count\[:log\]"),
    ("environment.stiffness=1:2", r"malformed axis"),
    ("environment.stiffness=a:2:3", r"start and stop must be numbers"),
    ("environment.stiffness=1:2:x", r"count must be a whole number >= 2, not 'x'"),
    ("environment.stiffness=1:2:1", r"count = 1: must be 2\.\.100000"),
    ("environment.stiffness=0:2:5:log", r"a log axis needs start > 0 and stop > 0"),
    ("environment.stiffness=1:2:5:lg", r"the 4th field must be 'log'"),
    ("environment.stiffness=2:2:5", r"start must be below stop"),
    ("environment.stiffness=1e4:1e2:5", r"start must be below stop \(got 10000 >= 100\)"),
    ("environment.stiffness=-1:2:5", r"environment.stiffness = -1.0: must be >= 0"),
    ("target.mass=0:2:5", r"target.mass = 0.0: must be >= 1e-06"),
    (
        "robot.interface=1:2:3",
        r"robot.interface = <Interface.TORQUE: 'torque'>: structural "
        r"\(Interface\), not a number",
    ),
    ("control.force_feedback=0:1:2", r"structural \(bool\)"),
    ("environment=0:1:2", r"a section, not a number; give one of environment.damping"),
    (
        "control.delay_steps=0:4:4",
        r"control.delay_steps is an integer; the grid values must be "
        r"whole numbers .* needs count = 5",
    ),
    ("control.delay_steps=-1:3:5", r"control.delay_steps = -1"),
]


@pytest.mark.parametrize("text,message", BAD_AXES)
def test_bad_axis_names_the_axis_and_what_is_allowed(lesson, text, message):
    with pytest.raises(ParameterError, match=message) as err:
        parse_axis(text, lesson, "--x")
    assert str(err.value).startswith("--x")
    assert "\n" not in str(err.value)


# ----------------------------------------------------- compiled numerics


def test_compiled_eigvals_match_lapack_on_badly_scaled_matrices():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 5, 8):
        scale = np.exp(rng.uniform(-6, 6, (300, 1, n)))
        A = rng.standard_normal((300, n, n)) * scale / scale.transpose(0, 2, 1)
        ev = fastlinalg.eigvals(A)
        ref = np.linalg.eigvals(A)
        rho, alpha = fastlinalg.spectral_extremes(A)
        np.testing.assert_allclose(rho, np.abs(ref).max(-1), rtol=1e-9)
        np.testing.assert_allclose(
            np.sort_complex(ev).real.max(-1), ref.real.max(-1), atol=1e-9 * np.abs(ref).max()
        )
        np.testing.assert_allclose(alpha, ref.real.max(-1), atol=1e-9 * np.abs(ref).max())
    bad = np.array([[[np.nan, 0.0], [0.0, 1.0]]])
    assert np.isnan(fastlinalg.spectral_extremes(bad)[0][0])


def test_compiled_expm_matches_scipy_and_is_as_accurate(lesson):
    rng = np.random.default_rng(1)
    X = rng.standard_normal((400, 4, 4)) * np.exp(rng.uniform(-8, 2, (400, 1, 1)))
    E, R = expm(X), scipy.linalg.expm(X)
    rel = np.linalg.norm(E - R, axis=(-2, -1)) / np.linalg.norm(R, axis=(-2, -1))
    assert rel.max() < 1e-12
    # Stiff contact, long samples: the worst plant matrices (norm up to 1e6).
    pb = ParameterBatch(
        lesson,
        {
            "environment.stiffness": np.geomspace(1.0, 1e8, 60)[None, :],
            "control.sample_time": np.geomspace(1e-5, 1e-1, 40)[:, None],
        },
    )
    Xp = closed_loop_augmented(pb)
    E, R = expm(Xp), scipy.linalg.expm(Xp)
    rel = np.linalg.norm(E - R, axis=(-2, -1)) / np.linalg.norm(R, axis=(-2, -1))
    assert rel.max() < 5e-12
    worst = np.unravel_index(np.argmax(rel), rel.shape)
    mpmath.mp.dps = 50
    exact = np.array(mpmath.expm(mpmath.matrix(Xp[worst].tolist())).tolist(), dtype=float)
    err_ours = np.linalg.norm(E[worst] - exact) / np.linalg.norm(exact)
    err_scipy = np.linalg.norm(R[worst] - exact) / np.linalg.norm(exact)
    assert err_ours <= max(err_scipy, 1e-13)


def closed_loop_augmented(pb: ParameterBatch) -> np.ndarray:
    """``[[A, B], [0, 0]] T`` of the contact plant (what zoh_discretize exponentiates)."""
    from compliant.models.plant import mode_matrices, plant_parameters, plant_structure

    A, B = mode_matrices(plant_structure(pb.scenario), plant_parameters(pb), True, 0)
    T = np.asarray(pb.get("control.sample_time"))
    S = np.broadcast_shapes(A.shape[:-2], T.shape)
    n, m = A.shape[-1], B.shape[-1]
    M = np.zeros(S + (n + m, n + m))
    M[..., :n, :n] = A
    M[..., :n, n:] = B
    return M * T[..., None, None]


# ------------------------------------- fast path == eigvals(closed_loop(...).A)


def _configurations():
    """Every structural option, sampled (seeded) so the test stays short."""
    rng = np.random.default_rng(7)
    out = []
    for arch in ("impedance", "admittance"):
        for interface in (Interface.TORQUE, Interface.POSITION):
            if arch == "impedance" and interface is Interface.POSITION:
                continue
            for delay in range(4):
                for loop in (0.0, 80.0):
                    if loop and interface is Interface.POSITION:
                        continue
                    disc = list(Discretization)[int(rng.integers(4))]
                    vel = list(VelocityEstimate)[int(rng.integers(2))]
                    cutoff = float(rng.choice([0.0, 40.0]))
                    ff = bool(rng.integers(2)) if arch == "impedance" else False
                    out.append((arch, interface, delay, loop, disc, vel, cutoff, ff))
    return out


@pytest.mark.parametrize("arch,interface,delay,loop,disc,vel,cutoff,ff", _configurations())
@pytest.mark.parametrize("sampled", [True, False])
def test_fast_path_matches_lapack_on_closed_loop(
    lesson, arch, interface, delay, loop, disc, vel, cutoff, ff, sampled
):
    sc = lesson.replace(
        **{
            "robot.interface": interface,
            "robot.torque_loop.bandwidth_hz": loop,
            "control.delay_steps": delay,
            "control.admittance_discretization": disc,
            "control.velocity_estimate": vel,
            "force_sensor.cutoff_hz": cutoff,
            "control.force_feedback": ff,
        }
    )
    rng = np.random.default_rng(zlib.crc32(repr((arch, interface, delay, loop, disc)).encode()))
    n = 40
    over = {
        "environment.stiffness": 10 ** rng.uniform(1, 7, n),
        "environment.damping": 10 ** rng.uniform(-1, 2, n),
        "target.mass": 10 ** rng.uniform(-0.5, 1.5, n),
        "target.damping": 10 ** rng.uniform(0, 2.5, n),
        "target.stiffness": 10 ** rng.uniform(0, 3.5, n),
        "robot.mass": 10 ** rng.uniform(0, 1.5, n),
        "control.sample_time": 10 ** rng.uniform(-4, -2, n),
    }
    if cutoff:
        over["force_sensor.cutoff_hz"] = 10 ** rng.uniform(0.5, 2.5, n)
    if loop:
        over["robot.torque_loop.bandwidth_hz"] = 10 ** rng.uniform(1, 3, n)
    pb = ParameterBatch(sc, over)
    ext = loop_extremes(pb, arch, sampled=sampled)
    ev = np.linalg.eigvals(closed_loop(pb, arch, sampled=sampled).A)
    rho = np.abs(ev).max(-1)
    alpha = ev.real.max(-1)
    np.testing.assert_allclose(ext.radius, rho, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ext.abscissa, alpha, rtol=1e-8, atol=1e-10 * rho.max())
    # The flags agree wherever the margin is above the rounding of the eigenvalues.
    ref = rho < 1 - RADIUS_TOL if sampled else alpha < -1e-11 * rho
    margin = np.abs(rho - 1) if sampled else np.abs(alpha) / rho
    clear = margin > 1e-8
    np.testing.assert_array_equal(ext.stable[clear], ref[clear])


def test_periodic_radius_is_per_sample():
    e = LoopExtremes(np.array([0.81, 1.21]), np.array([0.0, 0.0]), period=2, sampled=True)
    np.testing.assert_allclose(e.radius_per_sample, [0.9, 1.1])
    assert e.stable.tolist() == [True, False]


# ------------------------------------------------------------- grids


def test_map_equals_pointwise_closed_loop_with_grouped_integer_key(lesson):
    x = parse_axis("environment.stiffness=1e2:1e6:7:log", lesson)
    y = parse_axis("control.delay_steps=0:3:4", lesson)
    m = stability_map(lesson, "admittance", x, y, passive=False)
    assert m.stable.shape == (4, 7) and m.spectral_radius.shape == (4, 7)
    for i, d in enumerate(y.values):
        for j, k in enumerate(x.values):
            sc = lesson.replace(**{"control.delay_steps": int(d), "environment.stiffness": k})
            rho = np.abs(np.linalg.eigvals(closed_loop(ParameterBatch(sc), "admittance").A)).max()
            assert m.spectral_radius[i, j] == pytest.approx(rho, rel=1e-10)
            assert m.stable[i, j] == (rho < 1 - RADIUS_TOL)


def test_structural_zero_key_is_grouped_by_sign(lesson):
    x = make_axis(lesson, "robot.torque_loop.bandwidth_hz", [0.0, 50.0, 200.0])
    m = stability_map(lesson, "impedance", x, passive=False)
    for j, bw in enumerate(x.values):
        sc = lesson.replace(**{"robot.torque_loop.bandwidth_hz": bw})
        A = closed_loop(ParameterBatch(sc), "impedance").A
        assert A.shape[-1] == (3 if bw == 0 else 4)
        assert m.spectral_radius[j] == pytest.approx(np.abs(np.linalg.eigvals(A)).max(), rel=1e-10)


def test_progress_reports_every_batch(lesson):
    x = parse_axis("environment.stiffness=1e2:1e6:50:log", lesson)
    y = parse_axis("target.damping=1:100:30", lesson)
    calls = []
    res = evaluate_grid(
        lesson,
        x,
        y,
        lambda pb: {"n": np.ones(pb.shape)},
        chunk=200,
        progress=lambda done, total: calls.append((done, total)),
    )
    assert res["n"].shape == (30, 50) and np.all(res["n"] == 1)
    assert len(calls) > 5 and calls[-1] == (1500, 1500)
    assert all(a[0] < b[0] for a, b in zip(calls, calls[1:], strict=False))


def test_same_key_on_both_axes_is_an_error(lesson):
    x = parse_axis("environment.stiffness=1:2:3", lesson)
    with pytest.raises(ParameterError, match="different keys"):
        stability_map(lesson, "impedance", x, x, passive=False)


def test_small_sample_time_recovers_the_continuous_loop(lesson):
    """``ln(rho)/T_s`` tends to the continuous largest real part as ``T_s -> 0``."""
    sc = lesson.replace(**{"control.velocity_estimate": VelocityEstimate.MEASURED})
    cont = stability_map(
        sc,
        "impedance",
        make_axis(sc, "environment.stiffness", [500.0]),
        sampled=False,
        passive=False,
    ).max_real_part[0]
    errs = []
    for T in (1e-3, 1e-4, 1e-5):
        s = sc.replace(**{"control.sample_time": T})
        rho = loop_extremes(ParameterBatch(s), "impedance").radius[()]
        errs.append(abs(np.log(rho) / T - cont))
    assert errs[2] < 0.02 * abs(cont) and errs[2] < errs[1] < errs[0]


# --------------------------------------------- Colgate-Schenkel, virtual wall


def virtual_wall(b: float = 0.5, T: float = 1e-3, d: int = 0) -> Scenario:
    """A mass (1 kg, damping b) rendering the PD virtual wall: impedance, free space."""
    return Scenario(
        robot=Robot(mass=1.0, damping=b),
        environment=Environment(stiffness=0.0, damping=0.0),
        target=Target(mass=1.0, damping=0.0, stiffness=100.0),
        control=Control(sample_time=T, delay_steps=d),
        reference=Reference(position=0.01),
    )


def test_z_width_passive_region_is_colgate_schenkel():
    """Colgate and Schenkel (1997): passive iff b > K T / 2 + B (delay 0)."""
    sc = virtual_wall(b=0.5, T=1e-3)
    x, y = z_width_axes(sc, count=41)
    m = stability_map(sc, "impedance", x, y)
    K, B = np.meshgrid(x.values, y.values)
    margin = 0.5 - (K * 1e-3 / 2 + B)
    clear = np.abs(margin) > 1e-9
    np.testing.assert_array_equal(m.passive[clear], (margin > 0)[clear])
    assert 0.05 < m.passive.mean() < 0.08  # the triangle under the line: 1/16 of the view


def test_map_stability_edge_brackets_the_exact_boundary():
    """Each row's last stable column sits just below the exact K_max(B) of test_limits."""
    from tests.analysis.test_limits import kmax_exact

    sc = virtual_wall(b=0.5, T=1e-3, d=1)
    x = make_axis(sc, "target.stiffness", np.linspace(1.0, 3000.0, 600))
    y = make_axis(sc, "target.damping", [0.0, 0.5, 1.0, 2.0])
    m = stability_map(sc, "impedance", x, y, passive=False)
    for i, B in enumerate(y.values):
        k = kmax_exact(1.0, 0.5, B, 1e-3, 1)
        np.testing.assert_array_equal(m.stable[i], x.values < k)


def test_impedance_map_matches_python_control_at_sample_points(lesson):
    """Per-point python-control (ss, sample_system, feedback, poles) on a few grid points."""
    import control

    x = parse_axis("environment.stiffness=1e2:1e7:5:log", lesson)
    m = stability_map(lesson, "impedance", x, passive=False)
    for j, K in enumerate(x.values):
        M, D, Ke, De = 5.0, 2.0, K, 10.0
        plant = control.ss([[0, 1], [-Ke / M, -(D + De) / M]], [[0], [1 / M]], [[1, 0]], [[0]])
        Pd = control.sample_system(plant, 1e-3, method="zoh")
        # u = -K_d x - D_d (x - x_prev)/T  ->  C(z) = K_d + D_d (1 - z^-1)/T
        Cz = control.tf([200 + 30 / 1e-3, -30 / 1e-3], [1, 0], 1e-3)
        poles = control.poles(control.feedback(Pd, Cz))
        assert m.spectral_radius[j] == pytest.approx(np.abs(poles).max(), rel=1e-9)


def test_hybrid_map_uses_the_monodromy_per_sample(lesson):
    """Periodic loop (Ott et al. 2010 hybrid): radius per sample = rho(monodromy)**(1/N)."""
    sc = lesson.replace(**{"control.hybrid_duty": 0.3, "control.hybrid_period": 10})
    x = parse_axis("environment.stiffness=1e2:1e6:6:log", sc)
    y = parse_axis("control.hybrid_duty=0:1:3", sc)
    m = stability_map(sc, "hybrid", x, y)
    # The hybrid reads the force sensor (whose reading holds D_r v): never passive sampled.
    assert m.passive is not None and not m.passive.any()
    assert "ideal sampler" in m.passivity_method
    for i, duty in enumerate(y.values):
        s = sc.replace(**{"control.hybrid_duty": duty})
        cl = closed_loop(ParameterBatch(s, {"environment.stiffness": x.values}), "hybrid")
        rho = np.abs(np.linalg.eigvals(cl.A)).max(-1) ** (1.0 / cl.period)
        np.testing.assert_allclose(m.spectral_radius[i], rho, rtol=1e-10)


def test_passivity_on_an_environment_axis_is_broadcast_not_recomputed():
    # The port is the robot alone: the flags along environment.stiffness must equal a
    # direct point-by-point evaluation of the full grid.
    from compliant.analysis.maps import evaluate_grid, parse_axis, passive_of, stability_map
    from compliant.io.scenario import load
    from tests.conftest import EXAMPLES

    # Colgate-Schenkel: passive iff D_r > K_d T/2 + D_d = 100 T + 30: D_r = 30.5 splits T.
    sc = load(EXAMPLES / "lesson.toml").replace(**{"robot.damping": 30.5})
    x = parse_axis("environment.stiffness=1e2:1e6:7:log", sc)
    y = parse_axis("control.sample_time=1e-4:1e-2:5:log", sc)
    m = stability_map(sc, "impedance", x, y)
    full = evaluate_grid(sc, x, y, lambda pb: passive_of(pb, "impedance", True))["passive"]
    assert m.passive is not None
    np.testing.assert_array_equal(m.passive, full)
    assert full.any() and not full.all()
