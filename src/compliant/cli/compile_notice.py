"""One line with a progress bar while numba compiles a kernel, never a silent pause.

A kernel without a current ahead-of-time build (:mod:`compliant._aot`; a large
batch, a new lane pattern, an installation built without a compiler) is
compiled on first use, for seconds. Numba announces every compilation
(``numba:compile`` events); the first starts the line, each names its kernel
(adding "no ahead-of-time build" for a kernel the build should have compiled),
and the line ends saying how many were compiled (cached on disk afterwards).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from compliant._aot import available, kernel_of

LEAD = "compiling for first use on this machine (cached afterwards)"


class _Notice:
    def __init__(self, console: Console) -> None:
        self.console = console
        self.depth = 0
        self.count = 0
        self.missing: list[str] = []
        self.progress: Progress | None = None
        self.task: TaskID | None = None

    def on_start(self, event: Any) -> None:
        self.depth += 1
        if self.depth > 1:
            return
        self.count += 1
        disp = event.data.get("dispatcher")
        name = getattr(getattr(disp, "py_func", None), "__qualname__", "kernel")
        kernel = kernel_of(name)
        if kernel is not None and not available()[kernel]:
            # One of the kernels the package's build compiles ahead of time, whose
            # build is missing or stale here (python -m compliant._aot); with a
            # build, only large threaded batches compile it.
            self.missing.append(kernel)
            name += " (no ahead-of-time build)"
        if self.progress is None:
            self.progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TimeElapsedColumn(),
                console=self.console,
            )
            self.progress.start()
            self.task = self.progress.add_task(LEAD, total=None)
        assert self.task is not None
        self.progress.update(self.task, description=f"{LEAD}: {name}")

    def on_end(self, event: Any) -> None:
        self.depth -= 1

    def close(self, failed: bool) -> None:
        if self.progress is None or self.task is None:
            return
        done = f"compiled {self.count} kernel{'s' if self.count > 1 else ''} for first use"
        why = f"; no ahead-of-time build of {', '.join(self.missing)}" if self.missing else ""
        self.progress.update(
            self.task, description=f"{done} (cached afterwards{why})", total=1, completed=1
        )
        if failed:  # the error line stands alone
            self.progress.live.transient = True
        self.progress.stop()


@contextlib.contextmanager
def compile_notice(console: Console) -> Iterator[None]:
    """Show numba's compilations inside the block on ``console`` (one line).

    Only on a terminal: piped output and logs stay exactly the command's own
    (an error is still one line). If the block raises, the line is cleared.
    """
    if not console.is_terminal:
        yield
        return
    from numba.core import event

    notice = _Notice(console)

    class Listener(event.Listener):
        def on_start(self, ev: Any) -> None:
            notice.on_start(ev)

        def on_end(self, ev: Any) -> None:
            notice.on_end(ev)

    listener = Listener()
    event.register("numba:compile", listener)
    failed = True
    try:
        yield
        failed = False
    finally:
        event.unregister("numba:compile", listener)
        notice.close(failed)
