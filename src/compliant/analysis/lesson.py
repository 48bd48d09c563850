"""The lesson's five problems (Chapter 6, Lesson 5, section 10), worked with physical signs.

For each problem: what the lesson concluded, what is right
(``shared/design/physics.md`` section 2), and the numbers, each as a closed
form beside the tool's numeric result (and, where it differs, the value the
lesson's own formula gives). Numeric results come from the analysis
functions that ``compliant analyze`` uses; Problem 1 can also use the
simulator, which the caller passes in (``analysis`` does not import
``simulate``).

Scenarios: the lesson's example (section 9: ``M_r = 5``, ``D_r = 2``,
``K_e = 500``, ``D_e = 10``, ``M_d = 2``, ``D_d = 30``, ``K_d = 200``,
``x_d = 0.05``, ``T_s = 1 ms``), see :func:`lesson_scenario`; Problems 4 and 5
give no numbers, so representative ones are stated with them
(:func:`cobot_scenario`, :func:`hand_guiding_scenario`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from scipy.optimize import brentq

from compliant._lazy import deferred
from compliant.analysis import symbolic
from compliant.analysis.loops import closed_loop
from compliant.analysis.passivity import positive_real
from compliant.analysis.port import continuous_passivity, sampled_passivity
from compliant.analysis.steady import numeric_equilibrium, steady_state
from compliant.analysis.summary import RangeStability, range_stability
from compliant.controllers.base import architecture
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import (
    Architecture,
    Control,
    Discretization,
    Environment,
    ForceSensor,
    Interface,
    PositionLoop,
    Reference,
    Robot,
    Scenario,
    SensorKind,
    Simulation,
    Target,
    Task,
    TaskKind,
    TorqueLoop,
)

if TYPE_CHECKING:
    import control
else:
    control = deferred("control")

__all__ = [
    "Figure",
    "LessonProblem",
    "Simulator",
    "lesson_scenario",
    "lesson_admittance_scenario",
    "cobot_scenario",
    "hand_guiding_scenario",
    "problem1",
    "problem2",
    "problem3",
    "problem4",
    "problem5",
    "work_problems",
]


class _Run(Protocol):
    @property
    def final_position(self) -> float | None: ...

    @property
    def final_force(self) -> float | None: ...


#: ``simulate(scenario, architecture) -> result`` with ``final_position`` and ``final_force``.
Simulator = Callable[[Scenario, Architecture], _Run]


@dataclass(frozen=True)
class Figure:
    """One number of a problem: the closed form, the tool's value, the lesson's.

    Attributes
    ----------
    name : str
        What it is, with its symbol.
    unit : str
    closed_form : float or None
        From the corrected closed form.
    numeric : float or None
        From the tool (``source`` says which function).
    lesson : float or None
        What the lesson's own formula gives, where it differs.
    source : str
    rtol : float
        Relative tolerance of the agreement check (``abs`` floor ``1e-9``).
    """

    name: str
    unit: str
    closed_form: float | None
    numeric: float | None
    lesson: float | None = None
    source: str = ""
    rtol: float = 1e-6

    @property
    def agrees(self) -> bool | None:
        """Closed form and tool agree (None if either is missing)."""
        if self.closed_form is None or self.numeric is None:
            return None
        return math.isclose(self.closed_form, self.numeric, rel_tol=self.rtol, abs_tol=1e-9)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "unit": self.unit,
            "closed_form": self.closed_form,
            "numeric": self.numeric,
            "lesson": self.lesson,
            "source": self.source,
            "agrees": self.agrees,
        }


@dataclass(frozen=True)
class LessonProblem:
    """One worked problem.

    Attributes
    ----------
    number : int
    title : str
    lesson_says : str
        The lesson's conclusion, in one or two sentences.
    correct : str
        What is right, with physical signs.
    verdict : str
        ``"wrong"``, ``"right"`` or ``"right, with caveats"``.
    figures : tuple of Figure
    """

    number: int
    title: str
    lesson_says: str
    correct: str
    verdict: str
    figures: tuple[Figure, ...] = field(default_factory=tuple)

    @property
    def agrees(self) -> bool:
        """Every figure with both numbers agrees."""
        return all(f.agrees is not False for f in self.figures)

    def to_dict(self) -> dict[str, Any]:
        return {
            "number": self.number,
            "title": self.title,
            "lesson_says": self.lesson_says,
            "correct": self.correct,
            "verdict": self.verdict,
            "agrees": self.agrees,
            "figures": [f.to_dict() for f in self.figures],
        }


# ---------------------------------------------------------------- scenarios


def lesson_scenario() -> Scenario:
    """The lesson's section-9 example with the physical sign (``examples/lesson.toml``)."""
    return Scenario(
        name="lesson example",
        robot=Robot(
            mass=5.0,
            damping=2.0,
            stiffness=0.0,
            interface=Interface.TORQUE,
            torque_loop=TorqueLoop(0.0),
            position_loop=PositionLoop(1.0e5, 1414.0),
        ),
        environment=Environment(stiffness=500.0, damping=10.0, position=0.0),
        target=Target(mass=2.0, damping=30.0, stiffness=200.0),
        force_sensor=ForceSensor(SensorKind.WRIST),
        control=Control(sample_time=0.001),
        reference=Reference(position=0.05),
        simulation=Simulation(duration=5.0, initial_position=0.0, seed=0),
    )


def lesson_admittance_scenario() -> Scenario:
    """The lesson's admittance example: position hardware, P-only servo ``Kp = 1000``."""
    sc = lesson_scenario()
    return replace(
        sc,
        name="lesson admittance example",
        robot=replace(
            sc.robot, interface=Interface.POSITION, position_loop=PositionLoop(1000.0, 0.0)
        ),
    )


def cobot_scenario() -> Scenario:
    """Problem 4: the lesson's robot as a torque-controlled cobot with joint-torque sensing.

    The unknown compliant surface: ``K_e`` in [100, 1e5] N/m, ``D_e`` in [0, 50] N s/m.
    """
    sc = lesson_scenario()
    return replace(
        sc,
        name="torque-controlled cobot, unknown surface",
        force_sensor=ForceSensor(SensorKind.JOINT_TORQUE),
        environment=Environment(
            stiffness=500.0,
            damping=10.0,
            position=0.0,
            stiffness_range=(100.0, 1.0e5),
            damping_range=(0.0, 50.0),
        ),
        task=Task(TaskKind.SURFACE_FOLLOWING),
    )


def hand_guiding_scenario(virtual_mass: float = 75.0) -> Scenario:
    """Problem 5: a heavy position-controlled arm with a wrist F/T sensor, hand-guided.

    ``M_r = 50`` kg, ``D_r = 20`` N s/m, servo ``Kp = 1e6`` N/m with
    ``Kv = 2 sqrt(Kp M_r)`` (critically damped), ``T_s = 4 ms`` (a 250 Hz
    external-control interface), a pure damper target ``K_d = 0``,
    ``D_d = 150`` N s/m; the operator's arm holding the handle as the
    environment, ``K_e`` in [10, 2000] N/m, ``D_e`` in [0, 50] N s/m. (Let go,
    ``K_e = 0``, a pure-damper admittance has a neutral pole at ``z = 1`` by
    design: it stays where it is left.)
    """
    Kp, M_r = 1.0e6, 50.0
    return Scenario(
        name=f"hand-guiding, M_d = {virtual_mass:g} kg",
        robot=Robot(
            mass=M_r,
            damping=20.0,
            interface=Interface.POSITION,
            position_loop=PositionLoop(Kp, 2.0 * math.sqrt(Kp * M_r)),
        ),
        environment=Environment(
            stiffness=500.0,
            damping=10.0,
            position=0.0,
            stiffness_range=(10.0, 2000.0),
            damping_range=(0.0, 50.0),
        ),
        target=Target(mass=virtual_mass, damping=150.0, stiffness=0.0),
        force_sensor=ForceSensor(SensorKind.WRIST),
        control=Control(sample_time=0.004, admittance_discretization=Discretization.EXACT),
        reference=Reference(position=0.0),
        task=Task(TaskKind.HAND_GUIDING),
    )


# ---------------------------------------------------------------- helpers


def _values(sc: Scenario) -> dict[str, float]:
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
        "omega_tau": r.torque_loop.omega_tau or 1.0,
    }


def _dominant(poles: np.ndarray) -> complex:
    p = np.asarray(poles, complex)
    top = p[p.real >= p.real.max() - 1e-9 * max(1.0, abs(p.real.max()))]
    return complex(top[np.argmax(top.imag)])


def _continuous_poles(sc: Scenario, arch: Architecture) -> np.ndarray:
    return np.linalg.eigvals(closed_loop(ParameterBatch(sc), arch, sampled=False).A)


def _unstable_band(
    stable: np.ndarray, ks: np.ndarray, margin: Callable[[float], float]
) -> tuple[float, float] | None:
    """Edges of the unstable band: grid brackets refined by Brent's method on ``margin``.

    ``margin(k)`` is continuous in ``k`` and positive exactly where the loop is stable.
    """
    flips = np.nonzero(stable[1:] != stable[:-1])[0]
    if flips.size < 2:
        return None
    edges = [brentq(margin, ks[i], ks[i + 1], xtol=1e-12, rtol=1e-12) for i in flips[[0, -1]]]
    return float(edges[0]), float(edges[1])


# ---------------------------------------------------------------- problems


def problem1(simulate: Simulator | None = None) -> LessonProblem:
    """Rendered stiffness of the PD impedance law in contact (series springs)."""
    sc = lesson_scenario()
    K_d, K_e, x_d = sc.target.stiffness, sc.environment.stiffness, sc.reference.position
    p1 = symbolic.problem1_closed_forms()
    sub = {symbolic.K_d: K_d, symbolic.K_e: K_e, symbolic.sympy.Symbol("x_d", real=True): x_d}
    x_cf = float(p1.x_ss_lesson.subs(sub))
    f_cf = float(p1.f_ss.subs(sub))
    k_cf = float(p1.K_eff.subs(sub))
    eq = numeric_equilibrium(ParameterBatch(sc), Architecture.IMPEDANCE, sampled=True)
    ss = steady_state(sc, Architecture.IMPEDANCE)
    figures = [
        Figure(
            "x_ss, steady position",
            "m",
            x_cf,
            None if eq is None else eq[0],
            lesson=K_d * x_d / (K_d - K_e),
            source="fixed point of the sampled closed loop",
        ),
    ]
    if simulate is not None:
        run = simulate(sc, Architecture.IMPEDANCE)
        figures.append(
            Figure(
                "x_ss, steady position",
                "m",
                x_cf,
                run.final_position,
                source="simulation, 5 s at 1 kHz",
                rtol=1e-6,
            )
        )
        figures.append(
            Figure(
                "f_ext,ss, force on the robot",
                "N",
                f_cf,
                run.final_force,
                lesson=K_e * K_d * x_d / (K_d - K_e),
                source="simulation, 5 s at 1 kHz",
            )
        )
    figures.append(
        Figure(
            "K_eff = -f_ext,ss / x_d",
            "N/m",
            k_cf,
            ss.stiffness,
            lesson=K_e * K_d / (K_d - K_e),
            source="analysis.steady",
        )
    )
    rigid = steady_state(sc.replace(**{"environment.stiffness": 1e12}), Architecture.IMPEDANCE)
    figures.append(
        Figure(
            "K_eff as K_e -> oo (K_e = 1e12 N/m)",
            "N/m",
            float(p1.K_eff_rigid_limit.subs(sub)),
            rigid.stiffness,
            lesson=-K_d,
            source="analysis.steady",
            rtol=1e-9,
        )
    )
    return LessonProblem(
        1,
        "Rendered impedance under ideal torque control",
        "With F = K_e x added to the robot: x_ss = K_d x_d / (K_d - K_e) and "
        "K_eff = K_e K_d / (K_d - K_e), which tends to K_d as K_e -> oo.",
        "f_ext = -K_e (x - x_e) pushes back: x_ss = K_d x_d / (K_d + K_e), "
        "f_ext = -K_d K_e x_d / (K_d + K_e) and K_eff = K_d K_e / (K_d + K_e), springs in "
        "series, which does tend to K_d as K_e -> oo (the lesson's formula tends to -K_d "
        "and is negative for K_e > K_d). The robot does render K_d; the environment spring "
        "in series makes the stiffness from commanded penetration to force lower.",
        "wrong",
        tuple(figures),
    )


def problem2() -> LessonProblem:
    """Admittance with an ideal position servo on a spring: stable for every K_e."""
    sc = lesson_scenario().replace(**{"environment.damping": 0.0})
    M_d, D_d, K_d, K_e = (
        sc.target.mass,
        sc.target.damping,
        sc.target.stiffness,
        sc.environment.stiffness,
    )
    ideal = symbolic.derive_loop("admittance_ideal_servo")
    s_cf = _dominant(symbolic.substitute(ideal, _values(sc)))
    # A near-ideal servo: position hardware, Kp = 1e8 N/m, critically damped.
    Kp = 1.0e8
    stiff = sc.replace(
        **{
            "robot.interface": Interface.POSITION,
            "robot.position_loop.stiffness": Kp,
            "robot.position_loop.damping": 2.0 * math.sqrt(Kp * sc.robot.mass),
        }
    )
    s_num = _dominant(_continuous_poles(stiff, Architecture.ADMITTANCE))
    lesson_roots = np.roots([M_d, D_d, K_d - K_e])
    ks = np.concatenate([[0.0], np.geomspace(1.0, 1.0e5, 61)])
    grid = ParameterBatch(stiff, {"environment.stiffness": ks})
    worst = np.linalg.eigvals(closed_loop(grid, Architecture.ADMITTANCE, sampled=False).A)
    # dominant pair per K_e: the two poles with the largest real part
    top = np.sort(worst.real, axis=-1)[:, -1]
    cf_top = np.array([max(np.roots([M_d, D_d, K_d + k]).real) for k in ks])
    figures = [
        Figure(
            "dominant pole, real part (K_e = 500)",
            "rad/s",
            s_cf.real,
            s_num.real,
            lesson=float(lesson_roots.real.max()),
            source="continuous closed loop, servo Kp = 1e8 N/m",
            rtol=1e-3,
        ),
        Figure(
            "dominant pole, imaginary part (K_e = 500)",
            "rad/s",
            abs(s_cf.imag),
            abs(s_num.imag),
            lesson=float(np.abs(lesson_roots.imag).max()),
            source="continuous closed loop, servo Kp = 1e8 N/m",
            rtol=1e-3,
        ),
        Figure(
            "largest real part over K_e in [0, 1e5] N/m",
            "rad/s",
            float(cf_top.max()),
            float(top.max()),
            source="continuous closed loop, servo Kp = 1e8 N/m",
            rtol=1e-3,
        ),
    ]
    # Where the real instability comes from: the lesson's own P-only servo.
    adm = lesson_admittance_scenario()
    p_servo = symbolic.derive_loop("admittance_p_servo")
    s_p = _dominant(symbolic.substitute(p_servo, _values(adm)))
    s_pn = _dominant(_continuous_poles(adm, Architecture.ADMITTANCE))
    figures += [
        Figure(
            "lesson's P-only servo (Kp = 1000): dominant pole, real part",
            "rad/s",
            s_p.real,
            s_pn.real,
            source="continuous closed loop",
        ),
        Figure(
            "lesson's P-only servo (Kp = 1000): dominant pole, imaginary part",
            "rad/s",
            abs(s_p.imag),
            abs(s_pn.imag),
            source="continuous closed loop",
        ),
    ]
    kb = np.concatenate([[0.0], np.geomspace(1.0, 1.0e6, 241)])
    vals = _values(adm)
    routh_ok = np.array([symbolic.is_hurwitz_numeric(p_servo, {**vals, "K_e": k}) for k in kb])
    eig = np.linalg.eigvals(
        closed_loop(
            ParameterBatch(adm, {"environment.stiffness": kb}),
            Architecture.ADMITTANCE,
            sampled=False,
        ).A
    )
    num_ok = eig.real.max(axis=-1) < 0

    def routh_margin(k: float) -> float:
        return float(np.min(symbolic.evaluate_conditions(p_servo, {**vals, "K_e": k})))

    def eig_margin(k: float) -> float:
        cl = closed_loop(
            ParameterBatch(adm, {"environment.stiffness": np.asarray(k)}),
            Architecture.ADMITTANCE,
            sampled=False,
        )
        return -float(np.linalg.eigvals(cl.A).real.max())

    band_cf = _unstable_band(routh_ok, kb, routh_margin)
    band_num = _unstable_band(num_ok, kb, eig_margin)
    for i, edge in enumerate(("lower", "upper")):
        figures.append(
            Figure(
                f"lesson's P-only servo: {edge} edge of the unstable K_e band",
                "N/m",
                None if band_cf is None else band_cf[i],
                None if band_num is None else band_num[i],
                source="Routh-Hurwitz (sympy) vs closed-loop eigenvalues, edges by Brent's method",
            )
        )
    return LessonProblem(
        2,
        "Stability of admittance with a pure spring environment",
        "p(s) = M_d s^2 + D_d s + (K_d - K_e): stable only if K_d > K_e.",
        "With f_ext = -K_e x the polynomial is M_d s^2 + D_d s + (K_d + K_e): stable for every "
        "K_e >= 0 (K_e = 500 > K_d = 200 is stable, poles -7.5 +/- 17.1j). The real "
        "instability of admittance in stiff contact comes from the finite inner servo, "
        "sampling, delay and filtering: the lesson's own P-only servo (Kp = 1000, Kv = 0, "
        "M_d = 2 < M_r = 5) is unstable at K_e = 500 (poles 2.86 +/- 17.4j), on the band of "
        "K_e shown, not above a threshold.",
        "wrong",
        tuple(figures),
    )


def problem3() -> LessonProblem:
    """Positive-realness of the target impedance."""
    sc = lesson_scenario()
    t, T = sc.target, sc.control.sample_time
    Zd = control.tf([t.mass, t.damping, t.stiffness], [1.0, 0.0])
    pr = positive_real(Zd)
    lossless = positive_real(control.tf([t.mass, 0.0, t.stiffness], [1.0, 0.0]))
    cont = continuous_passivity(ParameterBatch(sc), Architecture.IMPEDANCE)
    samp = sampled_passivity(ParameterBatch(sc), Architecture.IMPEDANCE)
    figures = (
        Figure(
            "min Re Z_d(jw) = D_d",
            "N s/m",
            t.damping,
            pr.margin,
            source="analysis.passivity.positive_real",
        ),
        Figure(
            "Z_d positive real (1 = yes)",
            "",
            1.0,
            float(pr.passive),
            source="analysis.passivity.positive_real",
        ),
        Figure(
            "Z_d with D_d = 0 positive real (lossless; 1 = yes)",
            "",
            1.0,
            float(lossless.passive),
            source="analysis.passivity.positive_real",
        ),
        Figure(
            "rendered PD port passive, continuous (1 = yes)",
            "",
            1.0,
            float(cont.passive),
            source=cont.method,
        ),
        Figure(
            "required physical damping, sampled PD law: K_d T_s/2 + D_d",
            "N s/m",
            t.stiffness * T / 2.0 + t.damping,
            samp.required_damping,
            source=samp.method,
            rtol=1e-4,
        ),
        Figure(
            "rendered PD port passive, sampled (D_r = 2; 1 = yes)",
            "",
            float(sc.robot.damping > t.stiffness * T / 2.0 + t.damping),
            float(samp.passive),
            source=samp.method,
        ),
    )
    return LessonProblem(
        3,
        "Passivity of the mass-spring-damper impedance",
        "Z_d = M_d s + D_d + K_d/s with M_d > 0, D_d > 0, K_d >= 0 is positive real.",
        "Right: Re Z_d(jw) = D_d >= 0, the poles at 0 and oo are simple with residues K_d and "
        "M_d >= 0; D_d = 0 is still positive real (lossless), D_d > 0 strictly. But Z_d is the "
        "target, not the robot: the PD law renders M_r s + (D_r + D_d) + K_d/s (passive in "
        "continuous time), and sampled at T_s it is passive only if the physical damping "
        "exceeds K_d T_s/2 + D_d (Colgate and Schenkel 1997): 30.1 N s/m against D_r = 2 "
        "here, so the lesson's sampled impedance port is not passive.",
        "right, with caveats",
        figures,
    )


def _range(sc: Scenario, arch: Architecture, sampled: bool) -> RangeStability:
    return range_stability(ParameterBatch(sc), arch, sampled)


def problem4() -> LessonProblem:
    """Torque-controlled cobot, unknown compliant surface: impedance."""
    sc = cobot_scenario()
    pb = ParameterBatch(sc)
    t, T = sc.target, sc.control.sample_time
    imp_c = continuous_passivity(pb, Architecture.IMPEDANCE)
    imp_s = sampled_passivity(pb, Architecture.IMPEDANCE)
    adm_c = continuous_passivity(pb, Architecture.ADMITTANCE)
    r_imp, r_adm = (_range(sc, a, True) for a in (Architecture.IMPEDANCE, Architecture.ADMITTANCE))
    figures = (
        Figure(
            "impedance port passive, continuous (1 = yes)",
            "",
            1.0,
            float(imp_c.passive),
            source=imp_c.method,
        ),
        Figure(
            "impedance, sampled: required physical damping K_d T_s/2 + D_d",
            "N s/m",
            t.stiffness * T / 2.0 + t.damping,
            imp_s.required_damping,
            source=imp_s.method,
            rtol=1e-4,
        ),
        Figure(
            "impedance, sampled: worst spectral radius over K_e in [100, 1e5], D_e in [0, 50]",
            "",
            None,
            r_imp.worst,
            source="sampled closed loop",
        ),
        Figure(
            "admittance (software servo), continuous port passive iff M_d >= M_r (1 = yes)",
            "",
            float(t.mass >= sc.robot.mass),
            float(adm_c.passive),
            source=adm_c.method,
        ),
        Figure(
            "admittance, sampled: worst spectral radius over the same range",
            "",
            None,
            r_adm.worst,
            source="sampled closed loop",
        ),
        Figure(
            "admittance, sampled: K_e of the worst spectral radius",
            "N/m",
            None,
            r_adm.worst_stiffness,
            source="sampled closed loop",
        ),
    )
    verdict = "stable" if r_imp.stable else "NOT stable"
    return LessonProblem(
        4,
        "Qualitative design choice: torque-controlled cobot, unknown surface",
        "Impedance: torque control renders a passive Z_d, which gives robust stability with "
        "any passive surface.",
        "Impedance is the right choice, but the argument holds only in continuous time. "
        "Sampled at T_s the PD port is passive only if D_r > K_d T_s/2 + D_d "
        f"(Colgate-Schenkel: {t.stiffness * T / 2 + t.damping:g} N s/m, D_r = "
        f"{sc.robot.damping:g}); what holds is stability against the surface's range, "
        f"checked by the sampled eigenvalues ({verdict} over K_e in [100, 1e5] N/m). "
        "Admittance on this hardware (servo Kp = 1e5 N/m run in software) is "
        f"{'stable' if r_adm.stable else 'unstable'} over that range (worst spectral radius "
        f"{r_adm.worst:.4f} at K_e = {r_adm.worst_stiffness:g} N/m) and, with M_d < M_r, "
        "its port is not passive even in continuous time (Keemink et al. 2018).",
        "right, with caveats",
        figures,
    )


def problem5() -> LessonProblem:
    """Heavy position-controlled arm with a wrist sensor, hand-guiding: admittance."""
    light, heavy = hand_guiding_scenario(25.0), hand_guiding_scenario(75.0)
    pl = continuous_passivity(ParameterBatch(light), Architecture.ADMITTANCE)
    ph = continuous_passivity(ParameterBatch(heavy), Architecture.ADMITTANCE)
    rng = _range(heavy, Architecture.ADMITTANCE, True)
    t, T = heavy.target, heavy.control.sample_time
    euler = heavy.replace(**{"control.admittance_discretization": Discretization.EULER})

    def velocity_pole(sc: Scenario) -> float:
        # With K_d = 0 the virtual position is a pure integrator (z = 1); the
        # other pole is the virtual velocity's.
        A = architecture(Architecture.ADMITTANCE).controller(ParameterBatch(sc)).phases[0].law.A
        z = np.linalg.eigvals(A)
        return float(np.abs(z[np.argmax(np.abs(z - 1.0))]))

    figures = (
        Figure(
            "M_d = 0.5 M_r: continuous port passive (1 = yes)",
            "",
            0.0,
            float(pl.passive),
            source=pl.method,
        ),
        Figure(
            "M_d = 1.5 M_r: continuous port passive (1 = yes)",
            "",
            1.0,
            float(ph.passive),
            source=ph.method,
        ),
        Figure(
            "M_d = 1.5 M_r: worst sampled spectral radius, K_e in [10, 2000] N/m, D_e in [0, 50]",
            "",
            None,
            rng.worst,
            source="sampled closed loop",
        ),
        Figure(
            "exact discretization of M_d v' = -D_d v: |pole| = exp(-D_d T_s / M_d)",
            "",
            math.exp(-t.damping * T / t.mass),
            velocity_pole(heavy),
            source="eigenvalues of the sampled admittance law",
        ),
        Figure(
            "explicit Euler: |pole| = |1 - D_d T_s / M_d| (stable iff D_d T_s / M_d < 2)",
            "",
            abs(1.0 - t.damping * T / t.mass),
            velocity_pole(euler),
            source="eigenvalues of the sampled admittance law",
        ),
    )
    return LessonProblem(
        5,
        "Decision-flow application: heavy position-controlled arm, hand-guiding",
        "Admittance; M_d comparable to or larger than the robot's inertia, zeta ~ 1, K_d small "
        "or zero, discrete poles well inside the unit circle.",
        "Admittance is right. The mass rule is sharper than the lesson says: with a servo "
        "tracking virtual position and velocity the port is passive exactly when "
        "M_d >= M_r (Keemink, van der Kooij and Stienen 2018): a passivity condition, not "
        "a matter of noise filtering. With "
        "K_d = 0, zeta = D_d / (2 sqrt(M_d K_d)) is infinite and 'zeta ~ 1' means nothing: the "
        "figure is the virtual time constant M_d / D_d. Poles of the discretized admittance "
        "inside the unit circle are necessary, not sufficient: the loop with the operator "
        "must be checked over the operator's stiffness range.",
        "right, with caveats",
        figures,
    )


def lesson_loop(mode: str, limit: float = 1e10) -> float | None:
    """The lesson's printed Python loop (section 9.1), verbatim, with its sign error.

    Returns the time (s) at which ``|x|`` first exceeds ``limit`` within its 5 s,
    or None if it never does. Stops there, so no overflow is ever computed.
    """
    dt, n = 0.001, 5000
    M_r, D_r, K_e, D_e, M_d, D_d, K_d, x_d = 5.0, 2.0, 500.0, 10.0, 2.0, 30.0, 200.0, 0.05
    x = [0.0] * n
    v = [0.0] * n
    x_c = [0.0] * n
    v_c = 0.0
    for k in range(n - 1):
        F = K_e * x[k] + D_e * v[k]  # the lesson's environment force: a negative stiffness
        if mode == "impedance":
            F_u = K_d * (x_d - x[k]) + D_d * (0.0 - v[k])
            a = (F_u + F - D_r * v[k]) / M_r
            v[k + 1] = v[k] + dt * a
            x[k + 1] = x[k] + dt * v[k]
        else:
            v_c = 0.0 if k == 0 else (x_c[k] - x_c[k - 1]) / dt
            a_c = (F - D_d * v_c - K_d * (x_c[k] - x_d)) / M_d
            x_c[k + 1] = x_c[k] + dt * (v_c + dt * a_c)
            F_u = 1000.0 * (x_c[k] - x[k])
            a = (F_u + F - D_r * v[k]) / M_r
            v[k + 1] = v[k] + dt * a
            x[k + 1] = x[k] + dt * v[k + 1]
        if abs(x[k + 1]) > limit:
            return (k + 1) * dt
    return None


def printed_code() -> LessonProblem:
    """The lesson's section 9 code: what it does, and what the physical sign gives."""
    t_imp, t_adm = lesson_loop("impedance"), lesson_loop("admittance")
    sc = lesson_scenario()
    x_ss = steady_state(sc, Architecture.IMPEDANCE).position
    return LessonProblem(
        0,
        "The lesson's printed simulation (section 9.1)",
        "Its loop adds F = K_e x + D_e v to the robot and simulates both modes for 5 s.",
        "That F is a negative stiffness: both modes diverge (|x| passes 1e10 m within the 5 s). "
        "With f_ext = -(K_e x + D_e v) the impedance run settles at K_d x_d / (K_d + K_e).",
        "wrong",
        (
            Figure(
                "impedance: time |x| passes 1e10 m, the lesson's loop",
                "s",
                None,
                t_imp,
                source="the lesson's Python loop replayed verbatim",
            ),
            Figure(
                "admittance: time |x| passes 1e10 m, the lesson's loop",
                "s",
                None,
                t_adm,
                source="the lesson's Python loop replayed verbatim",
            ),
            Figure(
                "impedance, physical sign: steady position",
                "m",
                200 * 0.05 / 700,
                x_ss,
                source="analysis.steady",
            ),
        ),
    )


def work_problems(simulate: Simulator | None = None) -> tuple[LessonProblem, ...]:
    """The printed code, then the five problems (``simulate`` adds the simulated steady
    state to Problem 1)."""
    return (printed_code(), problem1(simulate), problem2(), problem3(), problem4(), problem5())
