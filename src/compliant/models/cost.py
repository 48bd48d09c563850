"""What a command will cost, estimated before it starts; refused past the limits.

Every scenario value may be within its own bounds while their combination asks
for more than any machine this tool runs on should give: ``T_s = 1e-7`` with
a one-hour run is 3.6e10 samples. Each command calls :func:`check` right after
reading the scenario and before any work; past a limit it raises
:class:`CostError` (one line: what the user wrote, the estimate, the limit).

The per-sample and per-state costs are peak resident memory measured on the
commands themselves (``benchmarks/bench_cost.py`` measures them again and
prints each estimate beside the measured peak); they are rounded up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from compliant.models.parameters import ParameterError, Scenario

#: Peak memory a command may use, bytes.
MEMORY_LIMIT = 2.0e9
#: Interpreter, numpy, scipy, numba and matplotlib loaded, bytes.
BASE_BYTES = 4.5e8
#: Peak bytes per simulated sample of one run, per command (measured, rounded up):
#: ``simulate`` keeps every architecture's trajectory (8 columns plus the
#: kernel's scratch); ``choose``/``tune``/``export`` keep a few runs; ``report``
#: keeps the transients of every candidate and environment.
BYTES_PER_SAMPLE = {
    "simulate": 170.0,  # per architecture
    "simulate --out": 80.0,  # added once: the CSV rows and the figure
    "choose": 320.0,
    "tune": 320.0,  # choose's evaluation of one architecture
    "export": 320.0,  # as tune, for the exported controller
    "report": 900.0,
}
#: The linear analysis of one scenario holds dense ``n x n`` matrices over a
#: frequency grid, ``n = delay_steps + STATES``: peak bytes per ``n**2``
#: (measured at delay_steps = 50 and 100: 0.73 and 1.73 GB; rounded up).
ANALYSIS_BYTES_PER_STATE2 = 1.3e5
#: States of the loop besides the delay line (plant, law, filter), rounded up.
STATES = 8
#: A map evaluates its grid a chunk at a time (analysis.maps.CHUNK points);
#: measured peak over the base, 40 000 points: 0.29 GB at delay_steps = 100
#: (0.62 GB in all), none at 0 and 20: bytes per point and state, rounded up.
MAP_BYTES_PER_STATE = 100.0
MAP_CHUNK = 32_768


class CostError(ParameterError):
    """The input is valid but too costly; ``str(err)`` names it, the estimate and the limit."""


@dataclass(frozen=True)
class Estimate:
    """Samples per run and peak memory (bytes) of one command on one scenario."""

    samples: int
    memory: float


def samples(sc: Scenario) -> int:
    """Samples one simulation of ``sc`` records (``duration / T_s``, plus the start)."""
    return int(math.ceil(sc.simulation.duration / sc.control.sample_time)) + 1


def estimate(sc: Scenario, command: str, runs: int = 1, out: bool = False) -> Estimate:
    """Peak memory of ``command`` on ``sc``; ``runs`` architectures for ``simulate``."""
    n = samples(sc)
    if command == "simulate":
        per = BYTES_PER_SAMPLE["simulate"] * runs + (
            BYTES_PER_SAMPLE["simulate --out"] if out else 0
        )
    else:
        per = BYTES_PER_SAMPLE[command]
    return Estimate(n, BASE_BYTES + per * n)


def check(sc: Scenario, command: str, runs: int = 1, out: bool = False) -> Estimate:
    """Raise :class:`CostError` if ``command`` on ``sc`` would pass :data:`MEMORY_LIMIT`."""
    e = estimate(sc, command, runs, out)
    if e.memory > MEMORY_LIMIT:
        per = (e.memory - BASE_BYTES) / e.samples
        most = int((MEMORY_LIMIT - BASE_BYTES) / per)
        raise CostError(
            f"simulation.duration = {sc.simulation.duration!r} s at control.sample_time = "
            f"{sc.control.sample_time!r} s is {e.samples:,} samples per run: {command} would "
            f"need about {e.memory / 1e9:.3g} GB, the limit is {MEMORY_LIMIT / 1e9:g} GB "
            f"(at most {most:,} samples: shorten the run or lengthen the sample time)"
        )
    return e


def analysis_memory(sc: Scenario, grid_points: int = 0) -> float:
    """Peak bytes of the linear analysis of ``sc`` (and of a map of ``grid_points``)."""
    n = float(sc.control.delay_steps + STATES)
    single = ANALYSIS_BYTES_PER_STATE2 * n**2
    grid = MAP_BYTES_PER_STATE * min(grid_points, MAP_CHUNK) * n
    return BASE_BYTES + max(single, grid)


def check_analysis(sc: Scenario, grid_points: int = 0, what: str = "the linear analysis") -> float:
    """Raise :class:`CostError` if analysing ``sc`` would pass :data:`MEMORY_LIMIT`."""
    mem = analysis_memory(sc, grid_points)
    if mem > MEMORY_LIMIT:
        d = sc.control.delay_steps
        most = (
            next(
                k
                for k in range(d, -1, -1)
                if analysis_memory(_with_delay(sc, k), grid_points) <= MEMORY_LIMIT
            )
            if analysis_memory(_with_delay(sc, 0), grid_points) <= MEMORY_LIMIT
            else None
        )
        grid = " with this grid, or fewer grid points" if grid_points else ""
        hint = (
            f"at most control.delay_steps = {most}{grid}"
            if most is not None
            else "use fewer grid points"
        )
        raise CostError(
            f"control.delay_steps = {d}: {what} works on {d + STATES}-state loops and "
            f"would need about {mem / 1e9:.3g} GB, the limit is {MEMORY_LIMIT / 1e9:g} GB "
            f"({hint})"
        )
    return mem


def _with_delay(sc: Scenario, k: int) -> Scenario:
    return sc.replace(**{"control.delay_steps": k})


__all__ = [
    "CostError",
    "Estimate",
    "analysis_memory",
    "check",
    "check_analysis",
    "estimate",
    "samples",
]
