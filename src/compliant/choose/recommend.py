"""Choose between impedance, admittance and the hybrid for a scenario, with reasons.

For each architecture the hardware can realise, tune it
(:func:`compliant.choose.tune.tune`), evaluate it over the environment range,
and rank the ones that meet every requirement by how faithfully they render
the requested target (stiffness and mass in free space, steady-state force),
then by how little the tuning had to change. The lesson's flowchart path is
reported beside the verdict, and where the numbers overrule it, that is said.
``"none"`` is an answer: neither works as specified, with what would have to
change.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from compliant._threads import single_threaded_blas
from compliant.choose.evaluate import (
    ROBUSTNESS_CAP,
    STIFFNESS_MARGIN,
    Evaluation,
    rendering_error,
)
from compliant.choose.flow import FlowPath, decision_flow
from compliant.choose.tune import TuneResult, tune
from compliant.models.parameters import Architecture, Scenario

CANDIDATES = (Architecture.IMPEDANCE, Architecture.ADMITTANCE, Architecture.HYBRID)
#: Fewer parts that can fail: impedance needs no force sensor, the hybrid needs both laws.
COMPLEXITY = {Architecture.IMPEDANCE: 0, Architecture.ADMITTANCE: 1, Architecture.HYBRID: 2}


@dataclass(frozen=True)
class Choice:
    """The verdict, its reasons, the flowchart path and every candidate."""

    scenario: Scenario
    recommendation: str
    reasons: tuple[str, ...]
    flow: FlowPath
    overruled: str | None
    candidates: dict[Architecture, TuneResult]
    ranking: tuple[Architecture, ...]
    suggestions: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        cands: dict[str, Any] = {}
        for arch, t in self.candidates.items():
            entry: dict[str, Any] = {"feasible": t.feasible}
            if not t.feasible:
                entry["reason"] = t.reason
            else:
                ev = t.evaluation
                assert ev is not None
                entry.update(ev.to_dict())
                entry["meets_requirements"] = t.satisfied
                entry["tuning"] = t.to_dict()
            cands[arch.value] = entry
        return {
            "recommendation": self.recommendation,
            "reasons": list(self.reasons),
            "decision_flow": list(self.flow.nodes),
            "decision_flow_answers": list(self.flow.answers),
            "flowchart_prefers": [a.value for a in self.flow.preferred],
            "numbers_overrule_flowchart": self.overruled,
            "ranking": [a.value for a in self.ranking],
            "suggestions": list(self.suggestions),
            "candidates": cands,
        }


def _fidelity(ev: Evaluation, requested: Scenario) -> float:
    """Rendering error against the requested target (see :func:`rendering_error`)."""
    return rendering_error(ev, requested)


def _margin_text(ev: Evaluation | None) -> str:
    if ev is None:
        return "-"
    lim = "at least " if ev.stiffness_margin >= ROBUSTNESS_CAP else ""
    return f"{lim}{ev.stiffness_margin:.3g}x the stiffest expected"


def _range_sentence(name: str, ev: Evaluation) -> str:
    lo, hi = ev.checked_range
    if ev.stable_over_range:
        return (
            f"{name} is stable for every environment stiffness from {lo:.3g} to {hi:.3g} "
            f"N/m ({STIFFNESS_MARGIN:g}x the stiffest expected), worst spectral radius "
            f"{ev.worst_spectral_radius:.5f} per sample at {ev.worst_stiffness:.3g} N/m"
        )
    gaps = _unstable_bands(ev)
    return (
        f"{name} is unstable for environment stiffness {gaps} (spectral radius up to "
        f"{ev.worst_spectral_radius:.4f} per sample at {ev.worst_stiffness:.3g} N/m)"
    )


def _unstable_bands(ev: Evaluation) -> str:
    lo, hi = ev.checked_range
    bands = []
    edge = lo
    for a, b in ev.stable_intervals:
        if a > edge * (1 + 1e-9):
            bands.append((edge, a))
        edge = max(edge, b)
    if edge < hi * (1 - 1e-9):
        bands.append((edge, hi))
    if not bands:
        return f"somewhere in [{lo:.3g}, {hi:.3g}] N/m"
    return ", ".join(f"{a:.3g}-{b:.3g} N/m" for a, b in bands)


def _candidate_reasons(arch: Architecture, t: TuneResult, requested: Scenario) -> list[str]:
    name = arch.value
    if not t.feasible:
        return [f"{name} is impossible on this hardware: {t.reason}"]
    ev = t.evaluation
    assert ev is not None
    out = [_range_sentence(name, ev)]
    if ev.passivity is not None:
        p = ev.passivity
        req = (
            ""
            if p.required_damping is None
            else f"; it needs at least {p.required_damping:.4g} N s/m of physical damping, the "
            f"robot has {ev.scenario.robot.damping:g}"
        )
        out.append(
            f"{name}'s port is {'passive' if p.passive else 'not passive'} at "
            f"{1 / ev.scenario.control.sample_time:g} Hz by the {p.method}{req}"
        )
    if ev.apparent_mass is not None:
        out.append(
            f"{name} renders {ev.apparent_mass:.3g} kg in free space (requested "
            f"{t.scenario.target.mass:.3g} kg)"
        )
    if ev.peak_force is not None:
        sat = " and saturates the actuator" if ev.saturates else ""
        out.append(
            f"{name}'s first-contact peak force is {ev.peak_force:.3g} N at most "
            f"(simulated at {ev.runs[0].stiffness:.3g} and {ev.runs[-1].stiffness:.3g} "
            f"N/m){sat}"
        )
    if ev.command_noise:
        out.append(
            f"sensor noise reaches {name}'s actuator as {ev.command_noise:.3g} N RMS "
            f"({ev.noise_gain:.3g} N per N of noise)"
        )
    if t.changes and t.satisfied:
        out.append(f"{name} tuning changed {', '.join(t.changes)} (binding: {t.binding})")
    if not t.satisfied:
        failed = [c for c in t.constraints if not c.satisfied]
        out.append(
            f"{name} cannot meet: "
            + "; ".join(
                f"{c.name} ({c.requirement}, got {c.value:.4g})"
                if c.value is not None
                else f"{c.name} ({c.requirement})"
                for c in failed
            )
        )
    return out


def _suggestions(sc: Scenario, cands: dict[Architecture, TuneResult]) -> list[str]:
    out: list[str] = []
    if not sc.force_sensor.present:
        out.append("add a force sensor (admittance control and the hybrid need one)")
    for arch, t in cands.items():
        if not t.feasible or t.satisfied:
            continue
        for c in t.constraints:
            if c.satisfied:
                continue
            if c.name == "stability over the environment range":
                out.append(
                    f"{arch.value}: lower the target stiffness, raise the virtual mass, "
                    f"or sample faster (T_s = {sc.control.sample_time:g} s now)"
                )
            elif c.name == "passivity":
                out.append(
                    f"{arch.value}: raise the physical damping or lower the target "
                    f"damping and stiffness (Colgate-Schenkel: D_r > K_d T_s/2 + D_d), "
                    f"or raise the virtual mass above the robot's {sc.robot.mass:g} kg"
                )
            elif c.name == "sensor noise":
                out.append(
                    f"{arch.value}: raise the virtual mass or low-pass the force "
                    f"(force_sensor.cutoff_hz)"
                )
            elif c.name == "first-contact force":
                out.append(
                    f"{arch.value}: lower the target stiffness or the approach speed "
                    f"(peak {c.value:.3g} N > {c.limit:g} N)"
                )
            elif c.name == "omega_n T_s":
                out.append(
                    f"{arch.value}: sample faster or lower omega_n (omega_n T_s = "
                    f"{c.value:.3g} > {c.limit:.3g})"
                )
    return list(dict.fromkeys(out))


def choose(
    sc: Scenario,
    zeta: float = 1.0,
    progress: Callable[[str], None] | None = None,
    target: str | None = None,
) -> Choice:
    """Recommend an architecture for ``sc``; see the module docstring.

    ``target``: an export target whose architecture is tuned with the law that
    controller runs (:func:`compliant.choose.tune.tune`).
    """
    flow = decision_flow(sc)
    cands: dict[Architecture, TuneResult] = {}
    with single_threaded_blas():
        for arch in CANDIDATES:
            if progress is not None:
                progress(arch.value)
            cands[arch] = tune(sc, arch, zeta, target)
    working = [a for a, t in cands.items() if t.feasible and t.satisfied]

    def robustness(a: Architecture) -> float:
        ev = cands[a].evaluation
        assert ev is not None
        # half-decade classes of the stiffness margin: 1000x and 900x rank alike
        return math.floor(2.0 * math.log10(max(ev.stiffness_margin, 1.0)))

    def score(a: Architecture) -> tuple[float, ...]:
        t = cands[a]
        assert t.evaluation is not None
        fid = round(_fidelity(t.evaluation, sc), 1)
        rest = (len(t.changes), COMPLEXITY[a], 0 if a in flow.preferred else 1)
        if sc.environment.known:
            return (fid, -robustness(a), *rest)
        return (-robustness(a), fid, *rest)

    ranking = tuple(sorted(working, key=score))
    reasons: list[str] = []
    if ranking:
        best = ranking[0]
        rec = best.value
        ev = cands[best].evaluation
        assert ev is not None
        basis = (
            "the environment is stiff and well known, so rendering accuracy ranks first"
            if sc.environment.known
            else "the environment is not well known, so robustness to a stiffer environment "
            "than expected ranks first, then rendering accuracy"
        )
        margins = ", ".join(f"{a.value} {_margin_text(cands[a].evaluation)}" for a in ranking)
        reasons.append(
            f"{rec} meets every requirement and ranks first among "
            f"{', '.join(a.value for a in ranking)}: {basis} (stable up to: {margins}; "
            f"rendering error of {rec}: {100 * _fidelity(ev, sc):.3g} % RMS of |Z_r/Z_d - 1| "
            f"around the requested target's corner frequency)"
        )
    else:
        rec = "none"
        reasons.append("no architecture meets every requirement as specified")
    for arch, t in cands.items():
        reasons.extend(_candidate_reasons(arch, t, sc))
    overruled = None
    if rec == "none":
        overruled = (
            f"the flowchart ({flow.text}) prefers "
            f"{' or '.join(a.value for a in flow.preferred)}, but none works here"
        )
    elif Architecture(rec) not in flow.preferred:
        why = [c for c in (cands[a] for a in flow.preferred) if not (c.feasible and c.satisfied)]
        because = "; ".join(
            (t.reason or "")
            if not t.feasible
            else ", ".join(f"{c.name}" for c in t.constraints if not c.satisfied)
            for t in why
        ) or (
            "it is less robust to a stiffer environment"
            if not sc.environment.known
            else "it renders the target less faithfully"
        )
        overruled = (
            f"the flowchart ({flow.text}) prefers "
            f"{' or '.join(a.value for a in flow.preferred)}; the numbers choose {rec} "
            f"({because})"
        )
    return Choice(
        sc, rec, tuple(reasons), flow, overruled, cands, ranking, tuple(_suggestions(sc, cands))
    )
