"""Stability-map throughput: the flag-only map vs dense eigenvalues vs python-control.

The map: sampled admittance control (lesson scenario, torque hardware, software
servo) in contact over ``environment.stiffness`` (1e2..1e7 N/m, log) x
``control.sample_time`` (1e-4..1e-2 s, log), 1000 x 1000 points
(:func:`compliant.analysis.maps.stability_map`, passivity off), two ways:

- the stable flag alone (``radius=False``): the plant's ZOH in closed form,
  the delta-operator Routh test at every point, eigenvalues only within
  ``FLAG_BAND`` of the boundary;
- the dense eigenvalue route (``radius=True``): spectral radius and flag at
  every point from the compiled QR iteration.

Their flags must agree wherever the radius is further than ``FLAG_BAND`` from
the boundary, and the radius wherever the flag-only map reports one (checked,
same run).

The obvious alternative, per point (on an evenly spread subsample, same run):
the plant ``control.ss`` in contact, ``control.sample_system(..., "zoh")``, the
controller's discrete state space (the library's own law, as a python-control
system), ``control.feedback`` and ``control.poles``. Both give the same spectral
radius (checked). Prints, for each, process CPU time per point (the machine is
shared; CPU time does not count the waits) as points/s per core and on all
cores, the wall time of this run, the ratios, and the machine.

Run: ``python benchmarks/bench_maps.py [--n 1000] [--baseline 400]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import control
import numba
import numpy as np

from compliant._threads import single_threaded_blas
from compliant.analysis.maps import FLAG_BAND, RADIUS_TOL, make_axis, stability_map
from compliant.controllers.base import architecture
from compliant.io.scenario import load
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import Architecture
from compliant.models.plant import mode_matrices, plant_parameters, plant_structure

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def python_control_radius(sc, K: float, T: float) -> float:
    """Spectral radius of the sampled admittance loop at one point, python-control only."""
    s = sc.replace(**{"environment.stiffness": K, "control.sample_time": T})
    pb = ParameterBatch(s)
    A, B = mode_matrices(plant_structure(s), plant_parameters(pb), True, 0)
    # Measurements m = [x, v, f_ext, x_d, v_d, a_d] (references zero): f_ext = -K_e x - D_e v.
    C = np.zeros((6, 2))
    C[0, 0] = C[1, 1] = 1.0
    C[2] = [-s.environment.stiffness, -s.environment.damping]
    plant = control.ss(A, B[:, :1], C, np.zeros((6, 1)))
    plant_d = control.sample_system(plant, T, method="zoh")
    ctrl = architecture(Architecture.ADMITTANCE).controller(pb, sampled=True).command_block(0)
    law = control.ss(ctrl.A, ctrl.B, ctrl.C, ctrl.D, dt=T)
    loop = control.feedback(plant_d, law, sign=+1)  # u_cmd = law(m): positive feedback
    return float(np.abs(control.poles(loop)).max())


def machine() -> str:
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} logical cores, numba {numba.__version__} "
        f"({numba.config.NUMBA_NUM_THREADS} threads), numpy {np.__version__}, "
        f"python-control {control.__version__}, Python {platform.python_version()}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="grid points per axis")
    ap.add_argument("--baseline", type=int, default=400, help="python-control points")
    args = ap.parse_args()
    sc = load(os.path.join(ROOT, "examples", "lesson.toml"))
    x = make_axis(sc, "environment.stiffness", np.geomspace(1e2, 1e7, args.n), log=True)
    y = make_axis(sc, "control.sample_time", np.geomspace(1e-4, 1e-2, args.n), log=True)
    small = make_axis(sc, "environment.stiffness", np.geomspace(1e2, 1e7, 50), log=True)
    for radius in (True, False):  # compile / load caches
        stability_map(sc, "admittance", small, y, passive=False, radius=radius)
    points = args.n * args.n

    def timed(radius: bool):
        walls, cpus = [], []
        with single_threaded_blas():
            for _ in range(3):
                t0, c0 = time.perf_counter(), time.process_time()
                out = stability_map(sc, "admittance", x, y, passive=False, radius=radius)
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
        return out, min(walls), min(cpus)

    fast, fwall, fcpu = timed(False)
    m, wall, cpu = timed(True)
    assert fast.spectral_radius is not None and m.spectral_radius is not None
    clear = np.abs(m.spectral_radius - (1 - RADIUS_TOL)) > FLAG_BAND
    flags_differ = int(np.sum(fast.stable[clear] != m.stable[clear]))
    flags_differ_all = int(np.sum(fast.stable != m.stable))
    shown = np.isfinite(fast.spectral_radius)
    rdev = (
        float(np.max(np.abs(fast.spectral_radius[shown] - m.spectral_radius[shown])))
        if shown.any()
        else 0.0
    )
    rng = np.random.default_rng(0)
    pick = rng.choice(points, size=min(args.baseline, points), replace=False)
    iy, ix = np.unravel_index(pick, m.shape)
    t0 = time.perf_counter()
    radii = [
        python_control_radius(sc, x.values[j], y.values[i]) for i, j in zip(iy, ix, strict=True)
    ]
    base = len(pick) / (time.perf_counter() - t0)
    dev = np.max(np.abs(np.array(radii) - m.spectral_radius[iy, ix]) / np.array(radii))
    print("machine:", machine())
    print(
        f"sampled admittance stability map, {args.n} x {args.n} = {points:,} points "
        f"(environment.stiffness x control.sample_time), spectral radius + stable flag"
    )
    cores = numba.config.NUMBA_NUM_THREADS

    def line(name: str, w: float, c: float) -> str:
        # The machine is shared: process CPU time per point is the figure that
        # does not depend on what else runs; wall time is shown beside it.
        return (
            f"  {name:22s}{c / points * 1e6:.3f} us CPU per point (best of 3, all threads) -> "
            f"{points / c:,.0f} points/s per core, {cores * points / c:,.0f} points/s on "
            f"{cores} idle cores; {w:.3f} s wall here ({points / w:,.0f} points/s)"
        )

    print(line("flag-only map:", fwall, fcpu))
    print(line("dense eigenvalue map:", wall, cpu))
    print(
        f"  python-control loop:  {base:,.0f} points/s (ss, sample_system, feedback, poles; "
        f"{len(pick)} points)"
    )
    print(
        f"  ratios (CPU per point): flag-only / dense {cpu / fcpu:.2f} x, "
        f"flag-only / python-control {points / fcpu / base:,.0f} x, dense / python-control "
        f"{points / cpu / base:,.0f} x (python-control: one thread, its wall rate)"
    )
    print(
        f"  agreement:            dense vs python-control: max relative difference of the "
        f"spectral radius {dev:.1e}"
    )
    print(
        f"                        flag-only vs dense: {flags_differ} flags differ further than "
        f"{FLAG_BAND:g} from the boundary ({flags_differ_all} anywhere); radius reported at "
        f"{int(shown.sum())} points (eigenvalues there), max difference {rdev:.1e}"
    )
    print(f"  stable points:        {100 * m.stable.mean():.1f} %")
    if flags_differ or rdev > 1e-12:
        raise SystemExit("flag-only map disagrees with the dense eigenvalues")


if __name__ == "__main__":
    main()
