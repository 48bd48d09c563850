"""Tune the target ``M_d, D_d, K_d`` (and the hybrid's duty) of one architecture.

Constraints, each reported with its value, limit and margin:

1. damping ratio of the rendered law ``zeta >= Z`` (default 1; the lesson's
   section 6), ``D_d`` set to meet it exactly;
2. ``omega_n T_s`` within :func:`compliant.choose.evaluate.omega_t_limit`;
3. sensor noise: noise-driven RMS actuator force below
   ``NOISE_FRACTION`` of the force budget (a heavier virtual mass filters it);
4. stable for every environment stiffness in ``[K_lo, 2 K_hi]`` and damping in
   its range (the stated margin: a factor 2 on the stiffest environment);
5. passive (sampled-data) when ``task.passive_required``;
6. first-contact peak force at most ``task.max_force`` (simulated at the
   softest and the stiffest environment).

Search: the requested stiffness is scaled down and the requested mass up, in
that order of preference (keep the stiffness the user asked for if at all
possible, then the lightest mass); for the hybrid the duty cycle (share of
admittance, which brings its accuracy) is tried from high to low. The first
candidate meeting every constraint wins; the constraint that forced the
change from the request is reported as binding.

``target`` (an export format name, ``--for``) fixes the law to what that
controller runs before tuning (:func:`compliant.choose.targets.target_law`),
for the architecture that controller runs; other architectures are tuned as
the scenario says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from compliant.choose.evaluate import (
    NOISE_FRACTION,
    STIFFNESS_MARGIN,
    Evaluation,
    evaluate,
    force_budget,
    rendered_mass,
    rendering_error,
)
from compliant.choose.targets import check_target, target_law
from compliant.models.parameters import (
    MAX_D,
    MAX_K,
    MAX_M,
    Architecture,
    ParameterError,
    Scenario,
    Target,
)

K_SCALES = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1, 0.05, 0.02, 0.01)
M_SCALES = (1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0)
DUTIES = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)


@dataclass(frozen=True)
class Constraint:
    """One tuning rule evaluated on a candidate."""

    name: str
    requirement: str
    value: float | None
    limit: float | None
    satisfied: bool
    margin: float | None
    detail: str = ""
    evaluated: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "requirement": self.requirement,
            "value": self.value,
            "limit": self.limit,
            "satisfied": self.satisfied,
            "evaluated": self.evaluated,
            "margin": self.margin,
            "detail": self.detail,
        }


def _rel(value: float, limit: float, upper: bool) -> float:
    """Relative slack: positive when satisfied."""
    scale = abs(limit) if limit != 0 else 1.0
    return (limit - value) / scale if upper else (value - limit) / scale


def constraints(
    ev: Evaluation, zeta_min: float, requested: Scenario | None = None
) -> tuple[Constraint, ...]:
    """The tuning rules on one evaluation (``requested``: the target asked for, for the
    rendering error; the evaluated scenario when None)."""
    sc = ev.scenario
    out: list[Constraint] = []
    if ev.zeta is None:
        out.append(
            Constraint(
                "damping ratio",
                f"zeta >= {zeta_min:g}",
                None,
                zeta_min,
                True,
                None,
                "K_d = 0: a velocity-type target has no damping ratio",
            )
        )
    else:
        out.append(
            Constraint(
                "damping ratio",
                f"zeta >= {zeta_min:g}",
                ev.zeta,
                zeta_min,
                ev.zeta >= zeta_min * (1 - 1e-9),
                _rel(ev.zeta, zeta_min, False),
            )
        )
    out.append(
        Constraint(
            "omega_n T_s",
            f"omega_n T_s <= {ev.omega_n_T_limit:.3g}",
            ev.omega_n_T,
            ev.omega_n_T_limit,
            ev.omega_n_T <= ev.omega_n_T_limit,
            _rel(ev.omega_n_T, ev.omega_n_T_limit, True),
        )
    )
    budget = force_budget(sc)
    if ev.command_noise is None or budget is None or sc.force_sensor.noise_std == 0:
        # Nothing to require (no noise, no budget, a law blind to the force), or the
        # figure could not be computed: then the rule is "not evaluated", never met.
        evaluated = sc.force_sensor.noise_std == 0 or budget is None or ev.noise_gain == 0
        detail = (
            "no sensor noise"
            if sc.force_sensor.noise_std == 0
            else "no force budget (task.max_force, robot.force_limit unset): not a requirement"
            if budget is None
            else "the law does not use the measured force"
            if ev.noise_gain == 0
            else "not evaluated: the loop is unstable, so the noise has no stationary variance"
        )
        out.append(
            Constraint(
                "sensor noise",
                "RMS noise force <= 10% of the force budget",
                ev.command_noise,
                None if budget is None else NOISE_FRACTION * budget,
                evaluated,
                None,
                detail,
                evaluated,
            )
        )
    else:
        lim = NOISE_FRACTION * budget
        out.append(
            Constraint(
                "sensor noise",
                f"RMS noise force <= {lim:.3g} N",
                ev.command_noise,
                lim,
                ev.command_noise <= lim,
                _rel(ev.command_noise, lim, True),
            )
        )
    lo, hi = ev.checked_range
    out.append(
        Constraint(
            "stability over the environment range",
            f"spectral radius < 1 for K_e in [{lo:.3g}, {hi:.3g}] N/m "
            f"({STIFFNESS_MARGIN:g}x the stiffest)",
            ev.worst_spectral_radius,
            1.0,
            ev.stable_over_range,
            _rel(ev.worst_spectral_radius, 1.0, True),
            f"worst at K_e = {ev.worst_stiffness:.4g} N/m",
        )
    )
    if sc.task.passive_required:
        p = ev.passivity
        if p is None:
            out.append(
                Constraint(
                    "passivity",
                    "passive port (task.passive_required)",
                    None,
                    None,
                    False,
                    None,
                    ev.passivity_note,
                )
            )
        else:
            req = p.required_damping
            out.append(
                Constraint(
                    "passivity",
                    "passive port (task.passive_required)",
                    sc.robot.damping,
                    req,
                    p.passive,
                    None
                    if req is None or not math.isfinite(req)
                    else _rel(sc.robot.damping, req, False),
                    f"{p.method}; physical damping {sc.robot.damping:g} N s/m"
                    + (f", required {req:.4g} N s/m" if req is not None else ""),
                )
            )
    if sc.task.max_rendering_error is not None:
        err = rendering_error(ev, requested if requested is not None else sc)
        lim = sc.task.max_rendering_error
        out.append(
            Constraint(
                "rendering error",
                f"RMS |Z_r/Z_d - 1| <= {100 * lim:g} % (task.max_rendering_error)",
                err,
                lim,
                err <= lim,
                _rel(err, lim, True) if math.isfinite(err) else None,
                "against the requested target, around its corner frequency",
            )
        )
    if sc.task.max_force is not None and ev.runs:
        peak = ev.peak_force or 0.0
        out.append(
            Constraint(
                "first-contact force",
                f"peak |f_ext| <= {sc.task.max_force:g} N",
                peak,
                sc.task.max_force,
                peak <= sc.task.max_force and all(r.stable for r in ev.runs),
                _rel(peak, sc.task.max_force, True),
                "simulated at the softest and stiffest environment",
            )
        )
    return tuple(out)


@dataclass(frozen=True)
class TuneResult:
    """Tuned parameters of one architecture, with every constraint and the binding one."""

    architecture: Architecture
    feasible: bool
    reason: str | None
    satisfied: bool
    scenario: Scenario
    evaluation: Evaluation | None
    constraints: tuple[Constraint, ...]
    binding: str | None
    changes: tuple[str, ...]
    candidates_tried: int

    @property
    def target(self) -> Target:
        return self.scenario.target

    def to_dict(self) -> dict[str, Any]:
        t = self.scenario.target
        out: dict[str, Any] = {
            "architecture": self.architecture.value,
            "feasible": self.feasible,
            "reason": self.reason,
            "satisfied": self.satisfied,
            "parameters": {
                "mass": rendered_mass(self.scenario, self.architecture),
                "damping": t.damping,
                "stiffness": t.stiffness,
            },
            "constraints": [c.to_dict() for c in self.constraints],
            "binding": self.binding,
            "changes": list(self.changes),
            "candidates_tried": self.candidates_tried,
        }
        if self.architecture is Architecture.HYBRID:
            out["hybrid_duty"] = self.scenario.control.hybrid_duty
            out["hybrid_period"] = self.scenario.control.hybrid_period
        return out


def with_target(
    sc: Scenario,
    arch: Architecture,
    stiffness: float,
    mass: float,
    zeta: float,
    duty: float | None = None,
) -> Scenario:
    """The scenario with a target of ``stiffness``, ``mass`` and damping ratio ``zeta``.

    ``D_d`` is the least damping giving the rendered law the ratio ``zeta``
    (for the PD law the robot's own ``D_r`` counts); with ``K_d = 0`` the
    requested damping is kept.
    """
    probe = sc.replace(**{"target.stiffness": stiffness, "target.mass": mass})
    if stiffness > 0:
        m = rendered_mass(probe, arch)
        k = stiffness + (
            sc.robot.stiffness
            if arch is Architecture.IMPEDANCE and not sc.control.force_feedback
            else 0.0
        )
        d = 2.0 * zeta * math.sqrt(m * k)
        if arch is Architecture.IMPEDANCE and not sc.control.force_feedback:
            d = max(0.0, d - sc.robot.damping)
        if not d <= MAX_D:
            raise ParameterError(
                f"damping ratio {zeta:g} needs target.damping = {d:.4g} N s/m with "
                f"M_d = {mass:g} kg, K_d = {stiffness:g} N/m; target.damping is at most {MAX_D:g}"
            )
    else:
        d = sc.target.damping
    changes: dict[str, Any] = {
        "target.stiffness": stiffness,
        "target.mass": mass,
        "target.damping": d,
    }
    if duty is not None:
        changes["control.hybrid_duty"] = duty
    return sc.replace(**changes)


def tune(
    sc: Scenario, arch: Architecture | str, zeta: float = 1.0, target: str | None = None
) -> TuneResult:
    """Tune ``arch`` on ``sc``; infeasible hardware is refused with its reason.

    ``target``: an export target (``"ros2-admittance"``, ``"franka-impedance"``);
    when it runs ``arch``, the law it runs is tuned (module docstring).
    """
    arch = Architecture(arch)
    if target is not None and check_target(target) is arch:
        sc = target_law(sc, target)
    why = sc.check_architecture(arch if arch is not Architecture.HYBRID else arch)
    if arch is Architecture.HYBRID and why is not None and sc.control.hybrid_duty is None:
        why = sc.replace(**{"control.hybrid_duty": 0.5}).check_architecture(arch)
    if why is not None:
        return TuneResult(arch, False, why, False, sc, None, (), None, (), 0)
    k0, m0 = sc.target.stiffness, sc.target.mass
    requested_duty = sc.control.hybrid_duty if sc.control.hybrid_duty is not None else 0.5
    duties: tuple[float | None, ...] = (
        (requested_duty, *(d for d in DUTIES if d != requested_duty))
        if arch is Architecture.HYBRID
        else (None,)
    )
    requested = with_target(sc, arch, k0, m0, zeta, duties[0])
    ev0 = evaluate(requested, arch)
    cons0 = constraints(ev0, zeta, sc)
    if all(c.satisfied for c in cons0):
        return _result(sc, arch, requested, ev0, cons0, cons0, 1)
    need_passivity = sc.task.passive_required
    tried = 1
    for ks in K_SCALES if k0 > 0 else (1.0,):
        for ms in M_SCALES:
            for duty in duties:
                if ks == 1.0 and ms == 1.0 and duty == duties[0]:
                    continue
                if k0 * ks > MAX_K or m0 * ms > MAX_M:
                    continue  # candidates stay inside the bounds a user may write
                try:
                    cand = with_target(sc, arch, k0 * ks, m0 * ms, zeta, duty)
                except ParameterError:
                    continue  # its damping would pass the bound: not a candidate
                tried += 1
                # Cheap rules first; simulations and full passivity only for survivors.
                ev = evaluate(cand, arch, simulate_runs=False, passivity=need_passivity)
                if not all(c.satisfied for c in constraints(ev, zeta, sc)):
                    continue
                ev = evaluate(cand, arch)
                cons = constraints(ev, zeta, sc)
                if all(c.satisfied for c in cons):
                    return _result(sc, arch, cand, ev, cons, cons0, tried)
    return TuneResult(
        arch,
        True,
        None,
        False,
        ev0.scenario,
        ev0,
        cons0,
        _binding(cons0),
        ("no candidate met every constraint",),
        tried,
    )


def _binding(cons: tuple[Constraint, ...]) -> str | None:
    failed = [c for c in cons if not c.satisfied]
    if failed:
        return failed[0].name
    slack = [c for c in cons if c.margin is not None]
    return min(slack, key=lambda c: c.margin or 0.0).name if slack else None


def _result(
    sc: Scenario,
    arch: Architecture,
    cand: Scenario,
    ev: Evaluation,
    cons: tuple[Constraint, ...],
    requested: tuple[Constraint, ...],
    tried: int,
) -> TuneResult:
    t0, t1 = sc.target, cand.target
    changes = []
    if not math.isclose(t1.stiffness, t0.stiffness, rel_tol=1e-12):
        changes.append(f"stiffness {t0.stiffness:.4g} -> {t1.stiffness:.4g} N/m")
    if not math.isclose(t1.mass, t0.mass, rel_tol=1e-12):
        changes.append(f"mass {t0.mass:.4g} -> {t1.mass:.4g} kg")
    if not math.isclose(t1.damping, t0.damping, rel_tol=1e-9, abs_tol=1e-12):
        changes.append(f"damping {t0.damping:.4g} -> {t1.damping:.4g} N s/m")
    d0, d1 = sc.control.hybrid_duty, cand.control.hybrid_duty
    if arch is Architecture.HYBRID and d0 is not None and d1 is not None and d1 != d0:
        changes.append(
            f"hybrid duty {d0:g} -> {d1:g} ({cand.control.hybrid_admittance_samples} of "
            f"{cand.control.hybrid_period} samples in admittance)"
        )
    failed_first = [c.name for c in requested if not c.satisfied]
    binding = failed_first[0] if failed_first else _binding(cons)
    return TuneResult(
        arch,
        True,
        None,
        True,
        replace(cand, name=f"{sc.name} (tuned for {arch.value})"),
        ev,
        cons,
        binding,
        tuple(changes),
        tried,
    )
