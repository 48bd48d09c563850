"""Workspace map: configurations per second, batched beside a plain per-configuration loop.

The Panda surface-following example (torque hardware, impedance), every axis:
stability at the gains, the stiffness limit (scan of three points per decade
plus bisection to 1 %) and the damping for stability where unstable.

Timed in the same run:

* ``compliant.analysis.workspace.workspace`` on N configurations (one batched
  loop analysis per axis and search step), after a warm-up on 50;
* the obvious alternative: a plain loop over configurations that reduces each
  one (``reduce`` on one row) and runs the same searches with one 1-DOF loop
  analysis per point (``loop_extremes`` on a one-point batch), timed on a
  subsample and scaled; its stiffness limits must equal the batched ones
  (checked).

Run: ``python benchmarks/bench_workspace.py [n_configurations]``
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from compliant.analysis.workspace import workspace
from compliant.io.scenario import load_arm
from compliant.models.arm import random_configurations

ROOT = Path(__file__).resolve().parents[1]


def plain(sc, q: np.ndarray) -> np.ndarray:
    """The per-configuration loop: one configuration at a time through the same analysis."""
    lims = []
    for row in q:
        w = workspace(replace(sc, configurations=row[None, :]))
        lims.append([m.stiffness_limit[0] for m in w.maps])
    return np.array(lims)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    sc = load_arm(ROOT / "examples" / "arm_panda_surface.toml")
    q = random_configurations(sc.arm, n, seed=1)
    workspace(replace(sc, configurations=q[:50]))  # warm-up (compiled kernels)
    t0 = time.perf_counter()
    w = workspace(replace(sc, configurations=q))
    t_batch = time.perf_counter() - t0
    sub = min(n, 20)
    t0 = time.perf_counter()
    lims = plain(sc, q[:sub])
    t_plain = (time.perf_counter() - t0) * n / sub
    batched = np.array([m.stiffness_limit[:sub] for m in w.maps]).T
    same = np.allclose(lims, batched, rtol=1e-12, equal_nan=True)
    print(f"workspace map, {n} Panda configurations x 6 axes, impedance")
    print(f"  batched:          {t_batch:8.2f} s  {n / t_batch:10.3g} configurations/s")
    print(
        f"  per-configuration loop (scaled from {sub}): {t_plain:8.2f} s  "
        f"{n / t_plain:10.3g} configurations/s"
    )
    print(f"  ratio: {t_plain / t_batch:.1f}x; stiffness limits identical: {same}")


if __name__ == "__main__":
    main()
