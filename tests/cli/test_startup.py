"""What a command loads: ``choose`` needs neither python-control nor sympy nor matplotlib.

Those imports cost about two seconds of every warm ``compliant choose`` (see the
README's benchmark section); the analysis defers python-control
(:mod:`compliant._lazy`) and the Euler limit has its closed form outside the
sympy module. Run in a fresh interpreter, through the real entry point.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = """
import json, sys
sys.argv = ["compliant", "choose", sys.argv[1]]
from compliant.cli import main
try:
    main()
except SystemExit as e:
    code = e.code
else:
    code = 0
heavy = ["control", "sympy", "matplotlib", "scipy.signal"]
sys.stderr.write(json.dumps({"code": code, "loaded": [m for m in heavy if m in sys.modules]}))
"""


def test_choose_imports_no_plotting_or_symbolic_library():
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    r = subprocess.run(
        [sys.executable, "-c", PROBE, str(ROOT / "examples" / "cobot_surface.toml")],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    info = json.loads(r.stderr.strip().splitlines()[-1])
    assert info["code"] in (0, None), r.stderr
    assert "recommendation:" in r.stdout
    assert info["loaded"] == []


def test_deferred_module_imports_on_first_use():
    from compliant._lazy import deferred

    mod = deferred("json")
    assert mod.dumps([1]) == "[1]"
    assert "json" in repr(mod)
