"""Hypothesis fuzz of scenario files (issue 11): no traceback, exit 0 or 2, no nan/inf,
no file left unless exit 0, peak memory under 2 GB.

The fuzz itself is ``tests/cli/fuzz_driver.py``; it runs in a subprocess so
that its peak resident memory (``resource.getrusage``) is its own. The budget
is a few dozen examples per strategy, derandomized (the same examples on every
CI run), with no per-example deadline and a bound on the whole run.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Examples per strategy (three strategies); COMPLIANT_FUZZ_EXAMPLES raises it locally.
EXAMPLES = int(os.environ.get("COMPLIANT_FUZZ_EXAMPLES", "12"))
#: Bound on the whole fuzz, seconds.
TIME_LIMIT = 600
MEMORY_LIMIT = 2e9


def test_fuzzed_scenario_files_keep_every_promise():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)])}
    r = subprocess.run(
        [sys.executable, "-m", "tests.cli.fuzz_driver", str(EXAMPLES)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIME_LIMIT,
    )
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    last = r.stdout.strip().splitlines()[-1]
    name, value = last.split()
    assert name == "peak_rss_bytes"
    assert 0 < int(value) < MEMORY_LIMIT, f"peak memory {int(value) / 1e9:.2f} GB"
