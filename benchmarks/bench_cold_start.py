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
and where a warm run's time goes (interpreter, imports, the command itself).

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


def _run(argv: list[str], env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=ROOT, timeout=900)
    wall = time.perf_counter() - t0
    if r.returncode:
        raise SystemExit(f"{' '.join(argv)} failed:\n{r.stderr[-2000:]}")
    return wall, r.stdout + r.stderr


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
            cold, text = _run(cmd, env)
            compiled = "compiled" in text and "for first use" in text
            warm = min(_run(cmd, env)[0] for _ in range(max(1, args.repeat)))
        goal = 1.5 * warm + 1.0
        results[label] = (cold, warm)
        print(
            f"  {label:28s} cold {cold:6.2f} s, warm {warm:6.2f} s, ratio {cold / warm:4.2f}; "
            f"goal cold <= 1.5 warm + 1 s = {goal:.2f} s: {'met' if cold <= goal else 'NOT met'}"
            f"{'; announced a compilation' if compiled else ''}"
        )
    (c1, w1), (c0, w0) = results.values()
    print(f"  first command, as installed vs JIT only: {c0 / c1:.2f}x faster")
    # Where a warm run's time goes.
    with tempfile.TemporaryDirectory(prefix="compliant-warm-") as tmp:
        env = _env(Path(tmp), True)
        _run(cmd, env)
        bare = min(_run([sys.executable, "-c", "pass"], env)[0] for _ in range(3))
        imports = min(
            _run([sys.executable, "-c", "import compliant.cli, compliant.choose.recommend"], env)[0]
            for _ in range(2)
        )
        whole = min(_run(cmd, env)[0] for _ in range(2))
    print(
        f"  warm breakdown: interpreter {bare:.2f} s, imports {imports - bare:.2f} s, "
        f"the command itself {whole - imports:.2f} s (total {whole:.2f} s)"
    )


if __name__ == "__main__":
    main()
