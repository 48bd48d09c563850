"""First command on a fresh machine vs the second: ``compliant choose`` cold and warm.

Each run is a new process, ``python -m compliant choose examples/cobot_surface.toml``,
with numba's cache (``NUMBA_CACHE_DIR``) and the generated-kernel cache
(``COMPLIANT_KERNEL_CACHE``) pointed at new, empty folders for the cold run and
reused by the warm run. Two installations are compared in the same run:

- as installed: the kernels ``choose`` calls come from their ahead-of-time
  build (:mod:`compliant._aot`) where it is current;
- the obvious alternative, JIT only (``COMPLIANT_AOT=0``): numba compiles
  every kernel on first use and loads it from its cache afterwards.

Prints both times, the ratio and the goal (cold within ``1.5 x warm + 1 s``),
the CPU time of each (on a shared machine the wall time varies with the other
jobs; CPU time much less), how many functions the cold run JIT-compiled
(entries numba wrote to the new cache), and where a warm run's time goes
(interpreter, imports, the command itself).

Run: ``python benchmarks/bench_cold_start.py [--example cobot_surface.toml]``
(in a source checkout, build the kernels first: ``python -m compliant._aot build``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _env(cache: Path, aot: bool) -> dict[str, str]:
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(cache / "numba")
    env["COMPLIANT_KERNEL_CACHE"] = str(cache / "kernels")
    env["COMPLIANT_AOT"] = "1" if aot else "0"
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _run(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system of the child) of one command, s."""
    before = os.times()
    t0 = time.perf_counter()
    r = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=ROOT, timeout=900)
    wall = time.perf_counter() - t0
    after = os.times()
    if r.returncode:
        raise SystemExit(f"{' '.join(argv)} failed:\n{r.stderr[-2000:]}")
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    return wall, cpu


def _compiled(cache: Path) -> int:
    """Functions numba compiled (and cached) so far under ``cache``: its index files."""
    return len(list((cache / "numba").rglob("*.nbi")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--example", default="cobot_surface.toml")
    ap.add_argument("--repeat", type=int, default=2, help="warm runs (best is kept)")
    args = ap.parse_args()
    cmd = [sys.executable, "-m", "compliant", "choose", str(ROOT / "examples" / args.example)]
    status = subprocess.run(
        [sys.executable, "-m", "compliant._aot"],
        env=_env(Path(tempfile.gettempdir()), True),
        capture_output=True,
        text=True,
        cwd=ROOT,
    ).stdout.strip()
    print(
        f"python {sys.version.split()[0]}, {os.cpu_count()} logical cores, load {os.getloadavg()}"
    )
    print("ahead-of-time kernels:", "; ".join(status.splitlines()) or "?")
    print(f"command: compliant choose examples/{args.example}")
    results = {}
    for label, aot in (("as installed", True), ("JIT only (COMPLIANT_AOT=0)", False)):
        with tempfile.TemporaryDirectory(prefix="compliant-cold-") as tmp:
            env = _env(Path(tmp), aot)
            cold, cold_cpu = _run(cmd, env)
            jitted = _compiled(Path(tmp))
            warms = [_run(cmd, env) for _ in range(max(1, args.repeat))]
            warm, warm_cpu = min(w for w, _ in warms), min(c for _, c in warms)
        goal = 1.5 * warm + 1.0
        results[label] = (cold, warm)
        print(
            f"  {label:28s} cold {cold:6.2f} s, warm {warm:6.2f} s, ratio {cold / warm:4.2f}; "
            f"goal cold <= 1.5 warm + 1 s = {goal:.2f} s: {'met' if cold <= goal else 'NOT met'}"
        )
        print(
            f"  {'':28s} CPU time: cold {cold_cpu:6.2f} s, warm {warm_cpu:6.2f} s, ratio "
            f"{cold_cpu / warm_cpu:4.2f}; the cold run JIT-compiled {jitted} functions"
        )
    (c1, w1), (c0, w0) = results.values()
    print(f"  first command, as installed vs JIT only: {c0 / c1:.2f}x faster")
    # Where a warm run's time goes (best of a few runs, wall and CPU).
    with tempfile.TemporaryDirectory(prefix="compliant-warm-") as tmp:
        env = _env(Path(tmp), True)
        _run(cmd, env)

        def best(argv: list[str], n: int) -> tuple[float, float]:
            runs = [_run(argv, env) for _ in range(n)]
            return min(w for w, _ in runs), min(c for _, c in runs)

        bare = best([sys.executable, "-c", "pass"], 3)
        load = "import compliant.cli, compliant.choose.recommend"
        imports = best([sys.executable, "-c", load], 3)
        whole = best(cmd, 3)
    for k, what in ((0, "wall"), (1, "CPU")):
        print(
            f"  warm breakdown ({what}): interpreter {bare[k]:.2f} s, imports "
            f"{imports[k] - bare[k]:.2f} s, the command itself {whole[k] - imports[k]:.2f} s "
            f"(total {whole[k]:.2f} s)"
        )


if __name__ == "__main__":
    main()
