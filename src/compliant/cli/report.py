"""`compliant report`: one self-contained HTML page for a scenario."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from compliant.cli.common import FileArg, UsageError, app, err, guarded, out
from compliant.io.scenario import load_any
from compliant.models.parameters import ParameterError, Scenario

if TYPE_CHECKING:
    from compliant.models.reduction import ArmScenario


def _arm_report(arm: ArmScenario, quick: bool) -> tuple[Scenario, str]:
    """The contact axis' 1-DOF scenario and the arm section's HTML."""
    from dataclasses import replace

    from compliant.analysis.arm import arm_properties
    from compliant.analysis.workspace import workspace
    from compliant.models.reduction import axis_scenarios
    from compliant.report.arm_html import arm_section

    name = arm.contact.name.lstrip("-")
    one = axis_scenarios(arm)[name]
    if isinstance(one, str):
        raise ParameterError(f"report: the contact axis has no 1-DOF model: {one}")
    if quick and arm.configurations.shape[0] > 200:
        arm = replace(arm, configurations=arm.configurations[:200])
    html = arm_section(arm_properties(arm), workspace(arm), arm.contact.name)
    return one, html


@contextlib.contextmanager
def _bar() -> Iterator[Callable[[str, int, int], None]]:
    """A rich progress bar on stderr: the computation's steps, then the figures."""
    with Progress(
        TextColumn("{task.description:<24}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        console=err,
        transient=True,
        disable=not err.is_terminal,
    ) as bar:
        tasks: dict[str, TaskID] = {}

        def update(step: str, done: int, total: int) -> None:
            phase = "drawing" if step.startswith(("drawing", "page")) else "computing"
            if phase not in tasks:
                tasks[phase] = bar.add_task(step, total=total)
            bar.update(tasks[phase], description=step, completed=done, total=total)

        yield update


def _check_output(path: Path) -> None:
    if path.is_dir():
        raise UsageError(f"-o {path}: is a folder; give a file name such as report.html")
    if not path.parent.is_dir():
        raise UsageError(f"-o {path}: folder {path.parent} does not exist")


def _write_atomically(path: Path, text: str) -> None:
    """Write ``text`` beside ``path`` and rename it into place (never a partial page)."""
    fd, tmp = tempfile.mkstemp(prefix=".compliant-report-", suffix=".html", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        # mkstemp creates the file 0600; give it the mode a plain open() would.
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@app.command()
@guarded
def report(
    file: FileArg,
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Where to write the HTML page.")
    ] = Path("report.html"),
    quick: Annotated[
        bool, typer.Option("--quick", help="Coarser stability map: a faster, smaller page.")
    ] = False,
) -> None:
    """One self-contained HTML page: verdict, flow, transients, impedance, poles, map, exports."""
    from compliant.report.build import build_report
    from compliant.report.html import render_html

    _check_output(output)
    loaded = load_any(file)
    arm = ""
    if isinstance(loaded, Scenario):
        sc = loaded
    else:  # an arm: its section, then the contact axis as a 1-DOF report
        sc, arm = _arm_report(loaded, quick)
    with _bar() as progress:
        data = build_report(sc, quick=quick, progress=progress, source=file.name)
        page = render_html(data, progress=progress, arm_section=arm)
    _write_atomically(output, page)
    out.print(
        f"wrote {output} ({len(page.encode()) / 1024:.0f} KiB): recommendation "
        f"{data.recommendation}",
        markup=False,
        highlight=False,
    )
