"""The per-architecture linear analysis against independent values.

References, each named where used:

- sympy derivations of the characteristic polynomials
  (:mod:`compliant.analysis.symbolic`, derived from the time-domain equations,
  not from the state matrices the analysis uses);
- physics.md section 2 item 4: the lesson's admittance example has
  continuous-time poles ``2.86 +/- 17.4j``;
- the ``T_s -> 0`` limit: ``ln(z) / T_s`` of the sampled eigenvalues tends to
  the continuous poles;
- the simulator: decay rate and oscillation frequency of linear in-contact runs;
- Colgate and Schenkel (1997), main theorem: for the virtual wall
  ``H(z) = K + B (1 - z^-1)/T`` the port is passive iff ``b > K T/2 + B``;
  a spring delayed by ``d`` samples, ``H = K z^-d``, needs ``b > (2d + 1) K T/2``
  (physics.md section 3; derived in ``tests/analysis/test_passivity.py``);
- the explicit-Euler limit ``omega_n T_s < 2 zeta`` (``zeta <= 1``),
  ``< 2 (zeta - sqrt(zeta^2 - 1))`` (``zeta > 1``), physics.md section 3;
- Keemink, van der Kooij and Stienen (2018), "Admittance control for physical
  human-robot interaction", IJRR 37(11): with a servo tracking virtual position
  and velocity the continuous port is passive iff ``M_d >= M_r``;
- python-control's KYP-lemma LMI (``control.ispassive``, McCourt and
  Antsaklis 2013) against the frequency test.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from compliant.analysis import symbolic
from compliant.analysis.loops import port_model
from compliant.analysis.passivity import discrete_positive_real, lmi_passive, positive_real
from compliant.analysis.port import EXACT_SAMPLED, SAMPLER
from compliant.analysis.summary import analyze, analyze_architecture, dominant_mode, tuning
from compliant.io.scenario import load
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import Discretization, Interface
from compliant.simulate.engine import simulate
from tests.conftest import EXAMPLES, vary


def values(sc):
    r, t, e = sc.robot, sc.target, sc.environment
    return {
        "M_r": r.mass,
        "D_r": r.damping,
        "K_r": r.stiffness,
        "M_d": t.mass,
        "D_d": t.damping,
        "K_d": t.stiffness,
        "K_e": e.stiffness,
        "D_e": e.damping,
        "Kp": r.position_loop.stiffness,
        "Kv": r.position_loop.damping,
        "omega_tau": r.torque_loop.omega_tau,
    }


def sort(p):
    p = np.asarray(p, complex)
    return p[np.lexsort((p.imag, p.real))]


# ---------------------------------------------------------------- continuous poles


@pytest.mark.parametrize(
    "arch, loop, changes",
    [
        ("impedance", "impedance_pd", {"robot__stiffness": 30.0}),
        ("impedance", "impedance_torque_loop", {"robot__torque_loop__bandwidth_hz": 15.0}),
        ("impedance", "impedance_inertia_shaping", {"control__force_feedback": True}),
        (
            "admittance",
            "admittance_pd_servo",
            {"robot__position_loop__stiffness": 2e4, "robot__position_loop__damping": 300.0},
        ),
        ("admittance", "admittance_pd_servo", {"robot__interface": Interface.POSITION}),
        (
            "admittance",
            "admittance_p_servo",
            {
                "robot__interface": Interface.POSITION,
                "robot__position_loop__stiffness": 1000.0,
                "robot__position_loop__damping": 0.0,
            },
        ),
    ],
)
def test_continuous_poles_are_the_roots_of_the_derived_polynomial(lesson, arch, loop, changes):
    sc = vary(lesson, **changes)
    res = analyze_architecture(sc, arch)
    roots = symbolic.substitute(symbolic.derive_loop(loop), values(sc))
    np.testing.assert_allclose(sort(res.continuous.poles), sort(roots), rtol=1e-8)
    # the python-control object a user takes further has the same poles
    np.testing.assert_allclose(sort(res.continuous.system.poles()), sort(roots), rtol=1e-8)


def test_lesson_admittance_example_poles():
    # physics.md section 2 item 4: 2.86 +/- 17.4j; unstable, sampled too.
    res = analyze(load(EXAMPLES / "lesson_admittance.toml"))
    adm = res["admittance"]
    assert adm.continuous.dominant.pole.real == pytest.approx(2.86, abs=5e-3)
    assert abs(adm.continuous.dominant.pole.imag) == pytest.approx(17.4, abs=0.05)
    assert not adm.continuous.stable and not adm.sampled.stable
    assert adm.sampled.spectral_radius > 1.0
    assert "not reached" in adm.steady_state.note
    imp = res["impedance"]
    assert not imp.feasible and "position" in imp.reason
    assert imp.to_dict() == {"feasible": False, "reason": imp.reason}


def test_dominant_mode_of_a_known_pair():
    m = dominant_mode(np.array([-3 + 4j, -3 - 4j, -50.0]))
    assert (m.frequency, m.damping_ratio) == pytest.approx((5.0, 0.6))
    # sampled: z = exp(s T) maps back to s
    T = 1e-3
    z = np.exp(np.array([-3 + 4j, -3 - 4j, -50.0, -1e9]) * T)
    ms = dominant_mode(z, T)
    assert ms.pole == pytest.approx(-3 + 4j, rel=1e-9)
    # a map over N samples: s = ln(z) / (N T)
    assert dominant_mode(z, T / 4, period=4).pole == pytest.approx(-3 + 4j, rel=1e-9)
    assert dominant_mode(np.zeros(3), T) is None


# ---------------------------------------------------------------- T_s -> 0


def _match_error(s_cont, z, T):
    s_samp = np.log(z[np.abs(z) > 0]) / T
    return max(float(np.min(np.abs(s_samp - s)) / abs(s)) for s in s_cont)


@pytest.mark.parametrize(
    "arch, changes",
    [
        ("impedance", {}),
        ("impedance", {"force_sensor__cutoff_hz": 40.0, "control__force_feedback": True}),
        ("admittance", {}),
        ("admittance", {"robot__interface": Interface.POSITION, "force_sensor__cutoff_hz": 40.0}),
        (
            "admittance",
            {
                "control__admittance_discretization": Discretization.TUSTIN,
                "control__delay_steps": 1,
            },
        ),
    ],
)
def test_sampled_eigenvalues_tend_to_the_continuous_poles(lesson, arch, changes):
    # The example's servo is critically damped (Kv = 2 sqrt(Kp M_r)): its double
    # pole splits as sqrt(T_s). An underdamped servo (Kv = 500) shows the O(T_s) rate.
    sc = vary(lesson, robot__position_loop__damping=500.0, **changes)
    s_cont = analyze_architecture(sc, arch).continuous.poles
    errors = []
    for T in (1e-3, 1e-4, 1e-5):
        cl = analyze_architecture(vary(sc, control__sample_time=T), arch).sampled
        errors.append(_match_error(s_cont, cl.eigenvalues, T))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3
    assert errors[1] / errors[2] == pytest.approx(10.0, rel=0.3)  # first order in T_s


# ---------------------------------------------------------------- simulator agreement


def _fit(t, e):
    """Decay rate and damped frequency of a decaying oscillation ``e(t)``."""
    i = np.flatnonzero(np.sign(e[:-1]) * np.sign(e[1:]) < 0)
    crossings = t[i] - e[i] * (t[i + 1] - t[i]) / (e[i + 1] - e[i])
    half = np.diff(crossings)
    omega = math.pi / float(np.mean(half))
    peaks, times = [], []
    for a, b in zip(i[:-1], i[1:], strict=True):
        k = a + 1 + int(np.argmax(np.abs(e[a + 1 : b + 1])))
        # parabolic refinement of the extremum
        y0, y1, y2 = np.abs(e[k - 1 : k + 2])
        d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        peaks.append(y1 - 0.25 * (y0 - y2) * d)
        times.append(t[k] + d * (t[1] - t[0]))
    sigma = float(np.mean(np.diff(np.log(peaks)) / np.diff(times)))
    return sigma, omega


@pytest.mark.parametrize(
    "arch, changes, t0, t1",
    [
        ("impedance", {"simulation__initial_position": 0.01}, 0.05, 2.0),
        ("admittance", {"simulation__initial_position": 0.01}, 0.3, 1.5),
        # the lesson's unstable P-only admittance (on a softer surface, where it grows
        # slowly enough): fit the growth while the contact holds
        (
            "admittance",
            {
                "robot__interface": Interface.POSITION,
                "robot__position_loop__stiffness": 1000.0,
                "robot__position_loop__damping": 0.0,
                "environment__stiffness": 100.0,
                "simulation__initial_position": 0.02,
                "simulation__duration": 2.0,
            },
            0.9,
            1.95,
        ),
    ],
)
def test_dominant_eigenvalue_matches_the_simulated_response(lesson, arch, changes, t0, t1):
    sc = vary(lesson, **changes)
    res = analyze_architecture(sc, arch)
    run = simulate(sc, arch)
    window = (run.t >= t0) & (run.t <= t1)
    assert np.all(run.contact[window] == 1)  # linear: the contact never opens
    sigma, omega = _fit(run.t[window], run.x[window] - res.steady_state.position)
    s = res.sampled.dominant.pole
    assert sigma == pytest.approx(s.real, rel=1e-2)
    assert omega == pytest.approx(abs(s.imag), rel=1e-3)


# ---------------------------------------------------------------- explicit Euler


@pytest.mark.parametrize("zeta", [0.2, 0.7, 1.0, 1.5, 3.0])
def test_explicit_euler_admittance_poles_leave_the_circle_at_the_limit(lesson, zeta):
    limit = symbolic.euler_stability_limit(zeta)
    M_d, K_d = 2.0, 200.0
    omega_n = math.sqrt(K_d / M_d)
    base = vary(
        lesson,
        target__damping=2 * zeta * math.sqrt(M_d * K_d),
        control__admittance_discretization=Discretization.EULER,
    )

    def radius(h, method=Discretization.EULER):
        sc = vary(base, control__sample_time=h / omega_n, control__admittance_discretization=method)
        tu = tuning(ParameterBatch(sc), "admittance")
        assert tu.omega_n_T_s == pytest.approx(h)
        return tu.law_spectral_radius

    assert radius(limit * (1 - 1e-4)) < 1.0 < radius(limit * (1 + 1e-4))
    assert radius(limit) == pytest.approx(1.0, abs=1e-9)
    # an exact (ZOH) discretization has no such limit
    assert radius(3 * limit, Discretization.EXACT) < 1.0
    assert tuning(ParameterBatch(base), "admittance").euler_limit == pytest.approx(limit)


# ---------------------------------------------------------------- Colgate-Schenkel


@pytest.mark.parametrize(
    "K, B, T",
    [(200.0, 30.0, 1e-3), (1e4, 5.0, 1e-3), (5e3, 0.0, 5e-4), (1e3, 50.0, 4e-3), (2e4, 10.0, 2e-4)],
)
def test_colgate_schenkel_virtual_wall(lesson, K, B, T):
    sc = vary(lesson, target__stiffness=K, target__damping=B, control__sample_time=T)
    samp = analyze_architecture(sc, "impedance").sampled
    assert samp.passivity.method == EXACT_SAMPLED and samp.passivity.exact
    assert samp.required_damping == pytest.approx(K * T / 2 + B, rel=1e-6)
    for factor, passive in ((0.99, False), (1.01, True)):
        sc2 = vary(sc, robot__damping=factor * (K * T / 2 + B))
        assert analyze_architecture(sc2, "impedance").sampled.passive is passive


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("K, T", [(1e3, 1e-3), (5e4, 2e-4)])
def test_colgate_schenkel_delayed_spring(lesson, d, K, T):
    sc = vary(
        lesson,
        target__stiffness=K,
        target__damping=0.0,
        control__sample_time=T,
        control__delay_steps=d,
    )
    samp = analyze_architecture(sc, "impedance").sampled
    assert samp.required_damping == pytest.approx((2 * d + 1) * K * T / 2, rel=1e-6)


def test_force_reading_law_is_not_passive_and_says_why(lesson):
    samp = analyze_architecture(lesson, "admittance").sampled
    assert samp.passivity.method == SAMPLER and samp.passivity.exact
    assert samp.required_damping == math.inf and samp.passive is False
    assert "force sensor" in samp.passivity.note
    d = samp.to_dict()["passivity"]
    assert d["method"] == SAMPLER and d["witness"]["mean_power"] < 0
    assert "witness found" in d["convergence"]


# ---------------------------------------------------------------- Keemink et al. 2018


@pytest.mark.parametrize("interface", [Interface.TORQUE, Interface.POSITION])
@pytest.mark.parametrize("ratio, passive", [(0.9, False), (1.1, True)])
def test_keemink_virtual_mass_condition(lesson, interface, ratio, passive):
    sc = vary(
        lesson,
        robot__interface=interface,
        robot__damping=0.0,
        target__mass=ratio * lesson.robot.mass,
    )
    cont = analyze_architecture(sc, "admittance").continuous
    assert cont.passivity.passive is passive


def test_keemink_with_physical_damping(lesson):
    sc = vary(lesson, target__mass=1.1 * lesson.robot.mass)  # D_r = 2 only helps
    assert analyze_architecture(sc, "admittance").continuous.passivity.passive


def test_pd_impedance_port_is_passive_for_every_gain(lesson):
    verdicts = [
        analyze_architecture(
            vary(lesson, robot__damping=d, target__stiffness=k), "impedance"
        ).continuous.passivity.passive
        for d in (0.0, 2.0, 10.0, 40.0)
        for k in (50.0, 200.0, 1000.0)
    ]
    assert all(verdicts)


# ---------------------------------------------------------------- LMI vs frequency test


def _minimal(sys):
    # A pure-damper target leaves an unobservable integrator (position) in the
    # port model; remove it (no slycot: through the transfer function).
    return control.ss(control.tf(sys).minreal(tol=1e-6))


LMI_CASES = [
    ("impedance", {}),
    ("impedance", {"control__force_feedback": True, "target__mass": 8.0}),
    ("impedance", {"control__force_feedback": True, "force_sensor__cutoff_hz": 20.0}),
    ("admittance", {"target__mass": 8.0}),
    ("admittance", {"target__mass": 2.0}),
    ("admittance", {"target__mass": 8.0, "robot__interface": Interface.POSITION}),
]


def test_lmi_and_frequency_test_agree_on_port_models(lesson):
    pytest.importorskip("cvxopt")
    verdicts = []
    for arch, changes in LMI_CASES:
        sc = vary(lesson, target__stiffness=0.0, **changes)
        for sampled in (False, True):
            A, B, C, D = port_model(ParameterBatch(sc), arch, sampled=sampled)
            sys = _minimal(control.ss(A, B, C, D, sc.control.sample_time if sampled else 0))
            freq = (discrete_positive_real if sampled else positive_real)(sys)
            if abs(freq.margin) < 1e-6 and not freq.passive:
                continue  # on the boundary the SDP solver is not reliable
            assert lmi_passive(sys) is freq.passive, (arch, changes, sampled)
            verdicts.append(freq.passive)
    assert verdicts.count(True) >= 3 and verdicts.count(False) >= 3


# ---------------------------------------------------------------- ranges


def test_range_stability_agrees_with_routh_hurwitz(lesson):
    # The lesson's P-only servo is unstable on a middle band of K_e only.
    adm = vary(
        lesson,
        robot__interface=Interface.POSITION,
        robot__position_loop__stiffness=1e3,
        robot__position_loop__damping=0.0,
    )
    loop = symbolic.derive_loop("admittance_p_servo")
    for rng in ((0.0, 20.0), (10.0, 1e5), (3e4, 1e6)):
        sc = vary(adm, environment__stiffness=rng[0], environment__stiffness_range=rng)
        r = analyze_architecture(sc, "admittance").continuous.range
        ks = np.concatenate([[rng[0]], np.geomspace(max(rng[0], rng[1] * 1e-6), rng[1], 41)])
        routh = [symbolic.is_hurwitz_numeric(loop, {**values(sc), "K_e": k}) for k in ks]
        assert r.stable is all(routh)
        if not r.stable:
            assert not symbolic.is_hurwitz_numeric(loop, {**values(sc), "K_e": r.worst_stiffness})


# ---------------------------------------------------------------- results and JSON


REQUIRED = {
    "continuous": {"poles", "stable", "passive"},
    "sampled": {"eigenvalues", "spectral_radius", "stable", "passive", "required_damping"},
    "steady_state": {"position", "force", "stiffness"},
}


def _check_fields(d):
    assert d["feasible"] is True
    for part, keys in REQUIRED.items():
        assert keys <= set(d[part]), part
    for key, part in (("poles", "continuous"), ("eigenvalues", "sampled")):
        assert all(len(p) == 2 for p in d[part][key])
    mags = [math.hypot(*p) for p in d["sampled"]["eigenvalues"]]
    assert d["sampled"]["spectral_radius"] == pytest.approx(
        max(mags) ** (1.0 / d["sampled"]["period"]), rel=1e-12
    )


def test_to_dict_has_the_fields_and_is_json_without_nan(lesson):
    from compliant.cli.common import clean

    sc = vary(lesson, target__stiffness=0.0)  # zeta = inf must not leak as NaN/inf
    data = analyze(sc).to_dict()
    assert set(data) == {"impedance", "admittance"}
    for d in data.values():
        _check_fields(d)
    text = json.dumps(clean(data), allow_nan=False)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text)["admittance"]["tuning"]["zeta"] is None


def test_hybrid_entry_only_when_configured(lesson):
    assert "hybrid" not in analyze(lesson).to_dict()
    data = analyze(vary(lesson, control__hybrid_duty=0.5)).to_dict()
    assert "hybrid" in data
    if data["hybrid"]["feasible"]:
        _check_fields(data["hybrid"])
    else:
        assert data["hybrid"]["reason"]


def test_sampled_statespace_is_the_one_sample_map(lesson):
    res = analyze_architecture(lesson, "impedance")
    sys = res.sampled.system
    assert sys.dt == lesson.control.sample_time
    np.testing.assert_allclose(
        np.sort(np.abs(sys.poles())), np.sort(np.abs(res.sampled.eigenvalues)), rtol=1e-12
    )
    assert sys.input_labels == ["x_d", "v_d", "a_d", "one"]


def test_hybrid_law_poles_are_its_admittance_samples_virtual_dynamics():
    """The hybrid's own law poles: the exact-ZOH virtual mass-spring-damper of its
    admittance samples, ``z = exp(lambda T_s)`` with ``M_d l^2 + D_d l + K_d = 0``
    (its impedance samples only track the robot and have no state of their own)."""
    import cmath

    from compliant.analysis.summary import tuning
    from compliant.io.scenario import load
    from compliant.models.batch import ParameterBatch
    from tests.conftest import EXAMPLES

    sc = load(EXAMPLES / "hybrid_unified.toml")
    tu = tuning(ParameterBatch(sc), "hybrid")
    t, T = sc.target, sc.control.sample_time
    disc = cmath.sqrt(t.damping**2 - 4 * t.mass * t.stiffness)
    want = sorted(
        (cmath.exp((-t.damping + s * disc) / (2 * t.mass) * T) for s in (1, -1)),
        key=lambda z: z.imag,
    )
    got = sorted(tu.law_poles, key=lambda z: z.imag)
    assert tu.law_phase == "admittance samples"
    assert np.allclose(got, want, rtol=0, atol=1e-12)
    assert tuning(ParameterBatch(sc), "admittance").law_phase == "every sample"
