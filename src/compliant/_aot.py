"""Ahead-of-time compiled kernels: the first command needs no JIT compiler.

Numba compiles a kernel on its first call: 20 s or more for the four that
``compliant choose`` calls (the single-run simulation loop, the batched matrix
exponential, the map pass and its 2-state plant ZOH), on every fresh machine. The package's build
(``pip install .``, ``setup.py``) therefore compiles those same functions ahead
of time with :mod:`numba.pycc`, one extension module each
(``compliant._aot_<name>``), and calls in the calling thread use them; batches
big enough to be split over threads keep the JIT (which releases the GIL and
targets the host CPU). The source is the same, so are the results (tests
compare them bit for bit).

An extension is used only where

* it was built from the kernel sources on disk now (each one carries the
  fingerprint of the files it was compiled from; a stale build is ignored), and
* every argument has the type it was compiled for (:data:`SIGNATURES`; pycc
  does not check types itself); and
* ``COMPLIANT_AOT`` is not ``0`` (the benchmark's JIT-only run).

Otherwise the JIT compiles, as before (the CLI then says so on one line).

``python -m compliant._aot build`` builds the extensions in place (a source
checkout); ``python -m compliant._aot status`` says which are in use, and
``python -m compliant._aot check`` also exits with status 1 when one is not
(CI, after installing).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

_HERE = Path(__file__).resolve().parent

#: Exported kernels: name -> (module, function, source files its code comes from).
KERNELS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "run_serial": ("compliant.simulate.kernel", "run_serial", ("simulate/kernel.py",)),
    "expm_range": ("compliant.models.plant", "_expm_range", ("models/plant.py",)),
    "loop_extremes": (
        "compliant.analysis.loopkernel",
        "_loop_extremes",
        ("analysis/loopkernel.py", "analysis/fastlinalg.py"),
    ),
    "zoh2_range": ("compliant.analysis.fastlinalg", "_zoh2_range", ("analysis/fastlinalg.py",)),
}

#: Argument types each kernel is compiled for (``repr`` of numba types; the types
#: of the calls ``choose``, ``simulate``, ``analyze`` and ``report`` make).
SIGNATURES: dict[str, tuple[str, ...]] = {
    "run_serial": (
        "Array(float64, 5, 'C', True, aligned=True)",
        "Array(float64, 4, 'C', True, aligned=True)",
        *("Array(float64, 2, 'C', False, aligned=True)",),
        *("Array(float64, 4, 'C', False, aligned=True)",) * 5,
        *("Array(int64, 2, 'C', False, aligned=True)",) * 2,
        "Array(int64, 1, 'C', False, aligned=True)",
        "int64",
        *("Array(float64, 2, 'C', False, aligned=True)",) * 5,
        "int64",
        "int64",
        "bool",
        "bool",
        "bool",
        "int64",
        "bool",
        "Array(float64, 3, 'C', False, aligned=True)",
        "Array(float64, 2, 'C', False, aligned=True)",
        "Array(int64, 1, 'C', False, aligned=True)",
    ),
    "expm_range": (
        "Array(float64, 3, 'C', False, aligned=True)",
        "Array(float64, 3, 'C', False, aligned=True)",
        "int64",
        "int64",
    ),
    "loop_extremes": (
        *("Array(float64, 3, 'C', False, aligned=True)",) * 2,
        "Array(int64, 1, 'C', False, aligned=True)",
        "Array(float64, 3, 'C', False, aligned=True)",
        "Array(int64, 1, 'C', False, aligned=True)",
        *("Array(float64, 4, 'C', False, aligned=True)",) * 5,
        "Array(int64, 1, 'C', False, aligned=True)",
        "int64",
        "Array(int64, 1, 'C', False, aligned=True)",
        "bool",
        "Array(float64, 1, 'C', False, aligned=True)",
        "float64",
        "float64",
        *("Array(float64, 1, 'C', False, aligned=True)",) * 2,
        "Array(int8, 1, 'C', False, aligned=True)",
        "Array(bool, 1, 'C', False, aligned=True)",
        "int64",
        "int64",
    ),
    "zoh2_range": (
        *("Array(float64, 3, 'C', False, aligned=True)",) * 2,
        "Array(float64, 1, 'C', False, aligned=True)",
        *("Array(float64, 3, 'C', False, aligned=True)",) * 2,
        "int64",
        "int64",
    ),
}


def fingerprint(name: str) -> int:
    """A 60-bit hash of the source files kernel ``name`` is compiled from."""
    h = hashlib.sha1(name.encode())
    for rel in KERNELS[name][2]:
        h.update((_HERE / rel).read_bytes())
    return int(h.hexdigest()[:15], 16)


@functools.cache
def _types(name: str) -> tuple[Any, ...]:
    from numba.core import types

    space = {k: getattr(types, k) for k in dir(types) if not k.startswith("_")}
    space["bool"] = types.boolean
    return tuple(eval(t, space) for t in SIGNATURES[name])  # noqa: S307 - our own literals


@functools.cache
def _extension(name: str) -> Any:
    if os.environ.get("COMPLIANT_AOT", "1") == "0":
        return None
    try:
        mod = importlib.import_module(f"compliant._aot_{name}")
    except ImportError:
        return None
    try:
        current = mod.fingerprint() == fingerprint(name)
    except (AttributeError, OSError):
        current = False
    return mod if current else None


def _fits(actual: Any, declared: Any) -> bool:
    if actual == declared:
        return True
    # A writable array passes for a read-only one (the kernel only reads it).
    from numba.core import types

    if not (isinstance(actual, types.Array) and isinstance(declared, types.Array)):
        return False
    a: Any = actual
    d: Any = declared
    return not d.mutable and a.copy(readonly=True) == d


def compiled(name: str, args: tuple[Any, ...]) -> Callable[..., Any] | None:
    """The ahead-of-time build of kernel ``name`` if it can take ``args``, else None."""
    mod = _extension(name)
    if mod is None:
        return None
    from numba import typeof

    sig = _types(name)
    if len(args) != len(sig) or not all(
        _fits(typeof(a), t) for a, t in zip(args, sig, strict=True)
    ):
        return None
    return getattr(mod, name)  # type: ignore[no-any-return]


def dispatch(name: str, jit: Callable[..., Any]) -> Callable[..., Any]:
    """``jit``, or its ahead-of-time build where the arguments fit (checked per call)."""

    def call(*args: Any) -> Any:
        return (compiled(name, args) or jit)(*args)

    return call


def available() -> dict[str, bool]:
    """Which kernels have a current ahead-of-time build in this installation."""
    return {name: _extension(name) is not None for name in KERNELS}


def kernel_of(function: str) -> str | None:
    """The kernel name whose JIT function is called ``function`` (None if not a kernel)."""
    for name, (_, attr, _) in KERNELS.items():
        if attr == function:
            return name
    return None


# ------------------------------------------------------------------ building


def _fingerprint_function(name: str) -> Callable[[], int]:
    ns: dict[str, Any] = {}
    exec(f"def fingerprint():\n    return {fingerprint(name)}\n", ns)  # noqa: S102
    return ns["fingerprint"]  # type: ignore[no-any-return]


def compiler(name: str) -> Any:
    """The :class:`numba.pycc.CC` of kernel ``name`` (module ``compliant._aot_<name>``)."""
    import warnings

    from numba import types

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending-deprecation notice
        from numba.pycc import CC

    module, attr, _ = KERNELS[name]
    fn = getattr(importlib.import_module(module), attr)
    cc = CC(f"_aot_{name}", source_module=__name__)
    cc.export(name, types.void(*_types(name)))(fn.py_func)
    cc.export("fingerprint", types.int64())(_fingerprint_function(name))
    return cc


def extensions() -> list[Any]:
    """setuptools extensions (optional: a failed build leaves the JIT in charge)."""
    return [compiler(name).distutils_extension(optional=True) for name in KERNELS]


def build_inplace(names: list[str] | None = None) -> None:
    """Compile the extensions next to this file (a source checkout)."""
    for name in names or list(KERNELS):
        cc = compiler(name)
        cc.output_dir = str(_HERE)
        cc.compile()
    _extension.cache_clear()


def main(argv: list[str]) -> int:
    if argv[:1] == ["build"]:
        build_inplace(argv[1:] or None)
    status = available()
    for name, ok in status.items():
        print(f"{name}: {'ahead-of-time build in use' if ok else 'JIT (no current build)'}")
    return 1 if argv[:1] == ["check"] and not all(status.values()) else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
