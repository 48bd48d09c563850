"""The report's arm section: per-axis table, workspace distributions, worst configuration."""

from __future__ import annotations

import numpy as np

from compliant.analysis.arm import QUANTITIES, ArmProperties, unit
from compliant.analysis.workspace import WorkspaceMap
from compliant.report.arm_figures import distribution_figure, workspace_figure
from compliant.report.figures import to_svg
from compliant.report.html import _e, _num, _table, scope_ids


def arm_section(props: ArmProperties, wmap: WorkspaceMap, contact_report_axis: str) -> str:
    """HTML of the arm section (a ``<section id="arm">``)."""
    sc = props.scenario
    d = props.to_dict()
    rows = []
    dist = d.get("distribution", {})
    for name, ax in d["axes"].items():
        if ax["held"] or not ax["movable"]:
            rows.append(
                [_e(name), "held by the contact" if ax["held"] else "not movable"] + [""] * 6
            )
            continue
        row = [_e(name)] + [
            f"{_num(ax[q])} {_e(unit(q, name))}" for q in QUANTITIES if q != "friction"
        ]
        dd = dist.get(name, {})
        row += [_num(dd.get("min")), _num(dd.get("median")), _num(dd.get("max"))]
        rows.append(row)
    table = _table(
        [
            "axis",
            "apparent mass",
            "damping",
            "force limit",
            "velocity limit",
            "mass min",
            "median",
            "max",
        ],
        rows,
    )
    wrows = []
    for m in wmap.maps:
        s = m.summary()
        wrows.append(
            [
                _e(m.axis),
                _e(m.architecture.value),
                f"{100 * (s['stable_fraction'] or 0):.1f} %",
                _num(s["spectral_radius"]["max"], ".6f"),
                "inf" if s["stiffness_limit"]["min"] is None else _num(s["stiffness_limit"]["min"]),
                str(s["unstable_count"]),
            ]
        )
    wtable = _table(
        [
            "axis",
            "architecture",
            "stable at the gains",
            "spectral radius max",
            "K_e limit min",
            "configurations failing",
        ],
        wrows,
    )
    worst = ""
    fails = [(m, m.failing()) for m in wmap.maps if m.failing().size]
    if fails:
        m, idx = max(fails, key=lambda p: float(np.nanmax(p[0].radius[p[1]])))
        j = int(idx[np.argmax(m.radius[idx])])
        q = ", ".join(f"{v:.3f}" for v in wmap.reduction.q[j])
        worst = (
            f'<p id="arm-worst">Worst configuration: #{j}, q = [{_e(q)}] rad: axis '
            f"{_e(m.axis)} ({_e(m.architecture.value)}) has spectral radius "
            f"{m.radius[j]:.6f}.</p>"
        )
    else:
        worst = (
            '<p id="arm-worst">The chosen gains are stable on every axis at every '
            "configuration.</p>"
        )
    figs = ""
    for i, fig in enumerate((distribution_figure(props), workspace_figure(wmap))):
        svg = scope_ids(to_svg(fig), f"arm{i}-")
        figs += f'<figure class="fig">{svg}</figure>'
    q0 = ", ".join(f"{v:.4g}" for v in sc.configuration)
    return (
        f'<section id="arm"><h2>Arm: {_e(sc.arm.name)} at {_e(sc.arm.frame)}</h2>'
        f"<p>Per-axis reduction at q = [{_e(q0)}] ({_e(sc.axes_frame.value)} axes; docs/arms.md), "
        f"and over {props.over.q.shape[0]} configurations ({_e(sc.configuration_source)}). "
        f"The rest of this report is the contact axis {_e(contact_report_axis)} as a 1-DOF "
        "scenario.</p>"
        f"{table}{wtable}{worst}{figs}</section>"
    )
