"""Build hook: the ahead-of-time compiled kernels (``compliant._aot``).

Everything else about the package is in ``pyproject.toml``. The kernels are
compiled with numba's ``pycc`` into extension modules, so that the first
command on a fresh machine runs without JIT compilation. Each is optional: if
one cannot be built, installation goes on and that kernel is compiled by the
JIT on first use instead (the CLI says so on one line, naming the kernel whose
build is missing; ``python -m compliant._aot`` lists them). With
``COMPLIANT_AOT_REQUIRED=1`` (CI) a kernel that fails to build fails the
installation instead, with the reason: ``pip -q`` hides this script's warnings.
"""

from __future__ import annotations

import os
import sys
import traceback

from setuptools import setup
from setuptools.command.build_ext import build_ext

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "src"))


class BuildExt(build_ext):
    """``build_ext`` that lets numba generate each kernel's object file first.

    A kernel that fails to build is left out (of the outputs and of the copy
    into the source tree of an editable install) instead of failing the install.
    """

    failed: set[str] = set()

    def build_extension(self, ext):  # type: ignore[no-untyped-def]
        try:
            prepare = getattr(ext, "_prepare_object_files", None)
            if prepare is not None:
                prepare(self)
            super().build_extension(ext)
        except Exception as err:  # noqa: BLE001 - optional: the JIT takes over
            if os.environ.get("COMPLIANT_AOT_REQUIRED", "0") == "1":
                traceback.print_exc()
                raise SystemExit(f"error: {ext.name} not built: {err}") from err
            self.failed.add(ext.name)
            print(
                f"warning: {ext.name} not built ({err}); it compiles on first use instead",
                file=sys.stderr,
            )

    def _built(self):  # type: ignore[no-untyped-def]
        return [e for e in self.extensions if e.name not in self.failed]

    def get_outputs(self):  # type: ignore[no-untyped-def]
        outputs = super().get_outputs()
        return [o for o in outputs if os.path.exists(o)] if self.failed else outputs

    def copy_extensions_to_source(self):  # type: ignore[no-untyped-def]
        keep = self.extensions
        self.extensions = self._built()
        try:
            super().copy_extensions_to_source()
        finally:
            self.extensions = keep


def ext_modules() -> list:
    try:
        from compliant._aot import extensions

        return extensions()
    except Exception as err:  # noqa: BLE001 - no numba at build time: JIT only
        if os.environ.get("COMPLIANT_AOT_REQUIRED", "0") == "1":
            raise SystemExit(f"error: no ahead-of-time kernels: {err}") from err
        print(
            f"warning: no ahead-of-time kernels ({err}); they compile on first use instead",
            file=sys.stderr,
        )
        return []


setup(ext_modules=ext_modules(), cmdclass={"build_ext": BuildExt})
