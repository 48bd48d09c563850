"""Ahead-of-time kernels (:mod:`compliant._aot`): the calls they serve, same bits as the JIT.

* The argument types of every call the dispatch sites make (single runs of
  each architecture, the plant's ZOH, a map pass with and without radii and
  its 2-state ZOH) are
  the types the extensions are compiled for; a kernel whose arguments change
  fails here with the line to put into ``SIGNATURES``.
* Where the extensions are built (``pip install .`` or
  ``python -m compliant._aot build``), each gives bit-identical results to the
  JIT on those same calls, and is refused for arguments of another type and
  when its fingerprint is not that of the sources.
* A JIT compilation inside a command is announced on one line (on a terminal),
  also where an extension is missing (the JIT then runs the kernel, and the
  line names the missing build).
"""

from __future__ import annotations

import io
import os
import sys
from typing import Any

import numba as nb
import numpy as np
import pytest
from rich.console import Console

from compliant import _aot
from compliant.analysis import fastlinalg, maps
from compliant.analysis.maps import loop_extremes
from compliant.models import plant
from compliant.models.batch import ParameterBatch
from compliant.simulate import engine


def _workload(lesson: Any, cobot: Any) -> None:
    for sc in (lesson, cobot):
        for arch in ("impedance", "admittance"):
            engine.simulate(sc, arch)
    engine.simulate(cobot.replace(**{"control.hybrid_duty": 0.5}), "hybrid")
    pb = ParameterBatch(lesson, {"environment.stiffness": np.geomspace(1e2, 1e6, 7)})
    for radius in (True, False):
        loop_extremes(pb, "admittance", radius=radius)


@pytest.fixture
def cobot():
    from compliant.io.scenario import load
    from tests.conftest import EXAMPLES

    return load(EXAMPLES / "cobot_surface.toml")


@pytest.fixture
def calls(monkeypatch, lesson, cobot) -> dict[str, list[tuple[Any, ...]]]:
    """Every call the dispatch sites offered to the ahead-of-time builds (JIT runs them)."""
    seen: dict[str, list[tuple[Any, ...]]] = {name: [] for name in _aot.KERNELS}

    def record(name: str, args: tuple[Any, ...]) -> None:
        seen[name].append(tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args))
        return None

    with monkeypatch.context() as m:
        m.setattr(_aot, "compiled", record)
        m.setattr(plant, "compiled", record)
        m.setattr(maps, "compiled", record)
        m.setattr(fastlinalg, "compiled", record)
        _workload(lesson, cobot)
    return seen


def test_signatures_are_those_of_the_calls(calls):
    for name, offered in calls.items():
        assert offered, f"no call reached the dispatch of {name}"
        declared = _aot._types(name)
        for args in offered:
            actual = tuple(nb.typeof(a) for a in args)
            fits = len(actual) == len(declared) and all(
                _aot._fits(a, d) for a, d in zip(actual, declared, strict=True)
            )
            assert fits, (
                f"{name} is now called with {tuple(repr(a) for a in actual)}; "
                f"update compliant._aot.SIGNATURES[{name!r}]"
            )


def _jit(name: str):
    module, attr, _ = _aot.KERNELS[name]
    import importlib

    return getattr(importlib.import_module(module), attr)


@pytest.mark.skipif(not all(_aot.available().values()), reason="ahead-of-time kernels not built")
def test_builds_give_the_jit_bits(calls):
    for name, offered in calls.items():
        for args in offered:
            mine = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
            theirs = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
            fn = _aot.compiled(name, tuple(mine))
            assert fn is not None, name
            fn(*mine)
            _jit(name)(*theirs)
            for a, b in zip(mine, theirs, strict=True):
                if isinstance(a, np.ndarray):
                    np.testing.assert_array_equal(a, b)


@pytest.mark.skipif(not _aot.available()["expm_range"], reason="ahead-of-time kernels not built")
def test_other_types_and_stale_builds_are_refused(monkeypatch):
    X = np.zeros((2, 3, 3))
    out = np.empty_like(X)
    assert _aot.compiled("expm_range", (X, out, 0, 2)) is not None
    assert _aot.compiled("expm_range", (X.astype(np.float32), out, 0, 2)) is None
    assert _aot.compiled("expm_range", (X[:, ::-1], out, 0, 2)) is None
    assert _aot.compiled("expm_range", (X, out, 0)) is None
    monkeypatch.setattr(_aot, "fingerprint", lambda name: -1)
    _aot._extension.cache_clear()
    try:
        assert _aot.compiled("expm_range", (X, out, 0, 2)) is None
    finally:
        monkeypatch.undo()
        _aot._extension.cache_clear()


def test_jit_compilation_is_announced_on_one_line():
    from compliant.cli.compile_notice import compile_notice

    @nb.njit(cache=False)
    def fresh(x):
        return x + 1.5

    buf = io.StringIO()
    with compile_notice(Console(file=buf, width=200, force_terminal=True)):
        assert fresh(1.0) == 2.5
    text = buf.getvalue()
    assert "compiled 1 kernel for first use" in text and "━" in text
    # Piped output is left alone (an error stays one line).
    piped = io.StringIO()
    with compile_notice(Console(file=piped, width=200)):
        assert fresh(2.0) == 3.5
    assert piped.getvalue() == ""


def test_missing_build_falls_back_to_the_announced_jit(monkeypatch):
    """A kernel whose extension is missing runs on the JIT, and its compilation says so.

    Simulates an installation where ``compliant._aot_expm_range`` was not built
    (the import fails), with a JIT dispatcher that has no disk cache (a fresh
    machine): the exponential still equals SciPy's, and the one-line notice
    names the kernel and the missing build.
    """
    import scipy.linalg

    from compliant.cli.compile_notice import compile_notice

    monkeypatch.setitem(sys.modules, "compliant._aot_expm_range", None)  # ImportError
    _aot._extension.cache_clear()
    try:
        assert not _aot.available()["expm_range"]
        X = np.array([[[0.0, 1.0, 0.0], [-400.0, -3.0, 0.2], [0.0, 0.0, 0.0]]]) * 1e-3
        assert _aot.compiled("expm_range", (X, np.empty_like(X), 0, 1)) is None
        fresh = nb.njit(nogil=True)(plant._expm_range.py_func)
        monkeypatch.setattr(plant, "_expm_range", fresh)
        buf = io.StringIO()
        with compile_notice(Console(file=buf, width=300, force_terminal=True)):
            E = plant.expm(X)
        np.testing.assert_allclose(E[0], scipy.linalg.expm(X[0]), rtol=0, atol=1e-14)
        assert fresh.signatures, "the JIT did not run"
        text = buf.getvalue()
        assert "compiled 1 kernel for first use" in text
        assert "no ahead-of-time build of expm_range" in text
    finally:
        monkeypatch.undo()
        _aot._extension.cache_clear()


def test_check_exits_nonzero_without_builds():
    """``python -m compliant._aot check`` fails (CI) where a kernel has no current build."""
    import subprocess

    env = dict(os.environ, COMPLIANT_AOT="0")
    r = subprocess.run(
        [sys.executable, "-m", "compliant._aot", "check"], env=env, capture_output=True, text=True
    )
    assert r.returncode == 1
    assert r.stdout.count("JIT (no current build)") == len(_aot.KERNELS)


def test_build_requirements_cover_what_the_kernels_need():
    """pip builds the kernels in an isolated environment holding only these packages.

    numba types ``@`` and ``np.linalg`` against SciPy's BLAS/LAPACK: without
    scipy there, the simulation kernel failed to build ("scipy 0.16+ is
    required for linear algebra") and silently fell back to the JIT, on a
    clean clone only (a later install found the multiplying helper in numba's
    cache under the source tree and built it).
    """
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    requires = tomllib.loads((root / "pyproject.toml").read_text())["build-system"]["requires"]
    names = {r.split(">")[0].split("=")[0].split("<")[0].strip().lower() for r in requires}
    assert {"numba", "numpy", "scipy", "setuptools"} <= names
