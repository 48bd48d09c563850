"""The report's own figures: decision flow, contact transients, energy, impedance, maps.

Each function consumes parts of :class:`compliant.report.build.ReportData`
(result objects) and computes nothing but plot coordinates; the style is
:data:`compliant.report.figures.STYLE`, one colour per architecture
(:func:`compliant.report.figures.color`). Matplotlib figures are returned
unshown; the flow diagram is built as SVG text directly (boxes and arrows need
no plotting library, and its text stays selectable).
"""

from __future__ import annotations

import html
import math
import textwrap
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator

from compliant.analysis.summary import ScenarioAnalysis
from compliant.choose.flow import EDGES, NODES, FlowPath
from compliant.models.parameters import Architecture, Scenario
from compliant.report.analysis_figures import pole_map_figure
from compliant.report.build import ArchitectureReport, ReportData
from compliant.report.figures import STYLE, _fig, color, plt
from compliant.report.map_figures import stability_map_figure
from compliant.simulate.results import SimulationResult

__all__ = [
    "energy_figure",
    "flow_svg",
    "impedance_figure",
    "map_figure",
    "poles_figure",
    "transients_figure",
]

#: Flow diagram geometry (px): box size, column pitch, row pitch, margin.
BOX_W, BOX_H, COL_W, ROW_H, MARGIN = 210, 46, 240, 96, 16
FLOW_ON = {"fill": "#fff1c2", "stroke": "#b86e00", "text": "#3b2500"}
FLOW_OFF = {"fill": "#f4f5f7", "stroke": "#9aa0a8", "text": "#4a4f57"}


def _major_ticks_only(fig: Figure) -> Figure:
    """No minor ticks on log axes: the grid follows the decades, and drawing the
    minor ticks of a dozen log axes was half of the report's drawing time."""
    for ax in fig.axes:
        for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
            if scale == "log":
                axis.set_minor_locator(NullLocator())
    return fig


# --------------------------------------------------------------- flow diagram


def _layout(edges: Sequence[tuple[str, str, str]], root: str) -> dict[str, tuple[float, int]]:
    """Tidy tree layout: ``(column, row)`` per node, leaves in order, parents centred."""
    children: dict[str, list[str]] = {}
    for a, b, _ in edges:
        children.setdefault(a, []).append(b)
    pos: dict[str, tuple[float, int]] = {}
    next_leaf = [0.0]

    def place(node: str, depth: int) -> float:
        kids = children.get(node, [])
        if not kids:
            col = next_leaf[0]
            next_leaf[0] += 1.0
        else:
            cols = [place(k, depth + 1) for k in kids]
            col = 0.5 * (min(cols) + max(cols))
        pos[node] = (col, depth)
        return col

    place(root, 0)
    return pos


def _text_lines(text: str, width: int = 30) -> list[str]:
    return textwrap.wrap(text, width) or [""]


def flow_svg(
    flow: FlowPath, nodes: dict[str, str] = NODES, edges: Sequence[tuple[str, str, str]] = EDGES
) -> str:
    """The lesson's decision flow as inline SVG, the scenario's path highlighted.

    Parameters
    ----------
    flow : FlowPath
        The path taken (:func:`compliant.choose.flow.decision_flow`).
    nodes, edges : the flowchart (:data:`compliant.choose.flow.NODES`, ``EDGES``).
    """
    on_nodes = set(flow.nodes)
    on_edges = set(zip(flow.nodes, flow.nodes[1:], strict=False))
    pos = _layout(edges, flow.nodes[0] if flow.nodes else "START")
    cols = max(c for c, _ in pos.values()) + 1
    rows = max(r for _, r in pos.values()) + 1
    width = int(MARGIN * 2 + (cols - 1) * COL_W + BOX_W)
    height = int(MARGIN * 2 + (rows - 1) * ROW_H + BOX_H)

    def centre(n: str) -> tuple[float, float]:
        c, r = pos[n]
        return MARGIN + BOX_W / 2 + c * COL_W, MARGIN + BOX_H / 2 + r * ROW_H

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="flow" width="{width}" '
        f'height="{height}" viewBox="0 0 {width} {height}" role="img" '
        f'aria-labelledby="flow-title">',
        f'<title id="flow-title">Decision flow: {html.escape(flow.text)}</title>',
        "<defs>",
    ]
    for name, st in (("on", FLOW_ON), ("off", FLOW_OFF)):
        out.append(
            f'<marker id="flow-arrow-{name}" viewBox="0 0 10 10" refX="10" refY="5" '
            f'markerWidth="7" markerHeight="7" orient="auto-start-reverse">'
            f'<path d="M0,0 L10,5 L0,10 z" fill="{st["stroke"]}"/></marker>'
        )
    out.append("</defs>")
    for a, b, label in edges:
        on = (a, b) in on_edges
        st = FLOW_ON if on else FLOW_OFF
        (x0, y0), (x1, y1) = centre(a), centre(b)
        y0 += BOX_H / 2
        y1 -= BOX_H / 2
        ym = 0.5 * (y0 + y1)
        out.append(
            f'<path class="edge{" on" if on else ""}" d="M{x0:.1f},{y0:.1f} V{ym:.1f} '
            f'H{x1:.1f} V{y1:.1f}" fill="none" stroke="{st["stroke"]}" '
            f'stroke-width="{2.6 if on else 1.2}" marker-end="url(#flow-arrow-'
            f'{"on" if on else "off"})"/>'
        )
        if label:
            lx = x1 if abs(x1 - x0) > 1 else x0
            weight = "bold" if on else "normal"
            out.append(
                f'<text x="{lx + 10:.1f}" y="{ym + 17:.1f}" font-size="11" '
                f'font-style="italic" font-weight="{weight}" fill="{st["text"]}">'
                f"{html.escape(label)}</text>"
            )
    for key, text in nodes.items():
        if key not in pos:
            continue
        on = key in on_nodes
        st = FLOW_ON if on else FLOW_OFF
        cx, cy = centre(key)
        out.append(
            f'<g class="node{" on" if on else ""}" data-node="{html.escape(key)}">'
            f'<rect x="{cx - BOX_W / 2:.1f}" y="{cy - BOX_H / 2:.1f}" width="{BOX_W}" '
            f'height="{BOX_H}" rx="8" fill="{st["fill"]}" stroke="{st["stroke"]}" '
            f'stroke-width="{2.6 if on else 1.0}"/>'
        )
        lines = _text_lines(text)
        y = cy - 7.0 * (len(lines) - 1) + 4.0
        for line in lines:
            out.append(
                f'<text x="{cx:.1f}" y="{y:.1f}" text-anchor="middle" font-size="12" '
                f'font-weight="{"bold" if on else "normal"}" fill="{st["text"]}">'
                f"{html.escape(line)}</text>"
            )
            y += 14.0
        out.append("</g>")
    out.append("</svg>")
    return "\n".join(out)


# ----------------------------------------------------------------- transients


def _command_label(arch: Architecture) -> str:
    return "x_d (reference)" if arch is Architecture.IMPEDANCE else "x_c (commanded)"


def _limits(values: list[np.ndarray], pad: float = 0.08) -> tuple[float, float] | None:
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return None
    lo = min(float(v.min()) for v in finite)
    hi = max(float(v.max()) for v in finite)
    span = hi - lo if hi > lo else max(abs(hi), 1e-9)
    return lo - pad * span, hi + pad * span


def transients_figure(parts: Sequence[ArchitectureReport], scenario: Scenario) -> Figure:
    """First contact at the softest and the stiffest environment, every architecture.

    Rows: position ``x`` with the command (``x_c``, or ``x_d`` for impedance)
    and the surface ``x_e``; the force on the robot ``f_ext``; the actuator
    force ``u``. Columns: softest, stiffest environment (one column when the
    range is one stiffness). The position axis is scaled to the motion and the
    admittance's virtual position; an impedance reference far beyond it is
    marked at the edge instead. A run that diverged is drawn up to where it
    stopped, the axes scaled to the runs that did not.
    """
    labels = [t.label for t in parts[0].transients] if parts else ["nominal"]
    n = len(labels)
    with plt.rc_context(STYLE):
        fig, axes = _fig(3, n, (10.0, 7.6 if n > 1 else 6.4))
        grid = np.array(axes).reshape(3, n)
        x_e = scenario.environment.position
        for j, label in enumerate(labels):
            ax_x, ax_f, ax_u = grid[:, j]
            keep: dict[str, list[np.ndarray]] = {"x": [np.array([x_e * 1e3])], "f": [], "u": []}
            references: list[tuple[ArchitectureReport, np.ndarray]] = []
            for p in parts:
                r = p.transients[j].result
                c = color(p.architecture.value)
                name = p.architecture.value
                ax_x.plot(r.t, r.x * 1e3, color=c, lw=1.3, label=f"{name}: x")
                ax_x.plot(
                    r.t,
                    r.x_c * 1e3,
                    color=c,
                    lw=0.8,
                    ls="--",
                    label=f"{name}: {_command_label(p.architecture)}",
                )
                ax_f.plot(r.t, r.f_ext, color=c, lw=1.2, label=name)
                ax_u.plot(r.t, r.u, color=c, lw=1.0, label=name)
                if r.diverged_at is not None:
                    for ax in (ax_x, ax_f, ax_u):
                        ax.axvline(r.diverged_at, color=c, ls=":", lw=1.0)
                    ax_f.annotate(
                        f"{name} diverged at {r.diverged_at:.3g} s",
                        (r.diverged_at, 0.0),
                        fontsize=8,
                        color=c,
                    )
                    continue
                keep["x"].append(r.x * 1e3)
                if p.architecture is Architecture.IMPEDANCE:
                    references.append((p, r.x_c * 1e3))
                else:
                    keep["x"].append(r.x_c * 1e3)
                keep["f"].append(r.f_ext)
                keep["u"].append(r.u)
            ax_x.axhline(x_e * 1e3, color="#555555", lw=0.8, ls=":", label="surface x_e")
            lim_x = _limits(keep["x"])
            for _, ref in references:
                # The reference joins the scale unless it would flatten the motion.
                if lim_x is not None:
                    wide = _limits([*keep["x"], ref])
                    if wide is not None and wide[1] - wide[0] <= 4.0 * (lim_x[1] - lim_x[0]):
                        lim_x = wide
            for ax, lim in ((ax_x, lim_x), (ax_f, _limits(keep["f"])), (ax_u, _limits(keep["u"]))):
                if lim is not None:
                    ax.set_ylim(*lim)
            if lim_x is not None:
                for p, ref in references:
                    off = (ref > lim_x[1]) | (ref < lim_x[0])
                    if off.any():
                        ax_x.annotate(
                            f"{p.architecture.value} x_d reaches {ref.max():.3g} mm (off scale)",
                            (0.99, 0.97),
                            xycoords="axes fraction",
                            ha="right",
                            va="top",
                            fontsize=8,
                            color=color(p.architecture.value),
                        )
            tr = parts[0].transients[j] if parts else None
            head = (
                (f"{label} environment: K_e = {tr.stiffness:.3g} N/m, D_e = {tr.damping:.3g} N s/m")
                if tr is not None
                else label
            )
            ax_x.set_title(head)
            ax_u.set_xlabel("time t (s)")
            if j == 0:
                ax_x.set_ylabel("position x (mm)")
                ax_f.set_ylabel("force on robot f_ext (N)")
                ax_u.set_ylabel("actuator force u (N)")
        handles, names = grid[0, 0].get_legend_handles_labels()
        fig.legend(
            handles,
            names,
            loc="outside upper center",
            ncol=min(len(names), 4),
            fontsize=8,
            frameon=False,
        )
    return fig


def energy_figure(parts: Sequence[ArchitectureReport]) -> Figure:
    """The passivity observer's energy and the controller's injected damping over the runs.

    Rows: observed energy (J; negative would be energy created), injected
    damping ``alpha`` (N s/m, 0 while the controller is idle). Columns: the
    tuned runs (softest, stiffest environment), then the run with the target as
    requested (nominal environment) where the parts carry one.
    """
    columns: list[tuple[str, list[tuple[Architecture, SimulationResult]]]] = []
    labels = [t.label for t in parts[0].transients] if parts else []
    for j, label in enumerate(labels):
        tr = parts[0].transients[j]
        columns.append(
            (
                f"tuned, {label} environment (K_e = {tr.stiffness:.3g} N/m)",
                [(p.architecture, p.transients[j].result) for p in parts],
            )
        )
    requested = [(p.architecture, p.requested_run) for p in parts if p.requested_run is not None]
    if requested:
        columns.append(
            (
                "requested target, nominal environment",
                [(a, r) for a, r in requested if r is not None],
            )
        )
    n = max(len(columns), 1)
    with plt.rc_context(STYLE):
        fig, axes = _fig(2, n, (10.0, 5.0))
        grid = np.array(axes).reshape(2, n)
        for j, (title, runs) in enumerate(columns):
            ax_e, ax_a = grid[:, j]
            for arch, r in runs:
                c = color(arch.value)
                ax_e.plot(r.t, r.observed_energy, color=c, lw=1.2, label=arch.value)
                ax_a.plot(r.t, r.pc_damping, color=c, lw=1.0, label=arch.value)
            ax_e.axhline(0.0, color="black", lw=0.8)
            ax_e.set_title(title, fontsize=9)
            ax_a.set_xlabel("time t (s)")
            if j == 0:
                ax_e.set_ylabel("observed energy (J)")
                ax_a.set_ylabel("injected damping (N s/m)")
        handles, names = grid[0, 0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, names, loc="outside upper center", ncol=len(names), frameon=False)
    return fig


# ------------------------------------------------------------ impedance, poles


def impedance_figure(parts: Sequence[ArchitectureReport], requested: Scenario) -> Figure:
    """Bode magnitude and phase of the rendered ``Z_r`` against the target, per architecture.

    Black: the requested target ``Z_d``; grey dashed: the tuned target where
    tuning changed it; solid colour: continuous (ideal controller; for the
    hybrid, the ``T_s -> 0`` limit of its sampled loop, the impedance law);
    dashed colour: sampled (force held, up to ``pi / T_s``, marked by a dotted
    line; for the hybrid, the fundamental of its periodic harmonic response).
    The matching band of the continuous curve is shaded.
    """
    n = max(len(parts), 1)
    t0 = requested.target
    with plt.rc_context(STYLE):
        fig, axes = _fig(2, n, (10.0, 5.6))
        grid = np.array(axes).reshape(2, n)
        for j, p in enumerate(parts):
            ax_m, ax_p = grid[:, j]
            a = p.analysis
            name = p.architecture.value
            c = color(name)
            cont = a.continuous.rendered if a.continuous is not None else None
            samp = a.sampled.rendered if a.sampled is not None else None
            if cont is not None:
                w = cont.omega
                jw = 1j * w
                Zreq = t0.mass * jw + t0.damping + t0.stiffness / jw
                ax_m.loglog(w, np.abs(Zreq), color="black", lw=1.6, label="requested Z_d")
                ax_p.semilogx(
                    w, np.degrees(np.angle(Zreq)), color="black", lw=1.6, label="requested Z_d"
                )
                tt = p.scenario.target
                if (tt.mass, tt.damping, tt.stiffness) != (t0.mass, t0.damping, t0.stiffness):
                    ax_m.loglog(
                        w,
                        np.abs(cont.Z_target),
                        color="#888888",
                        lw=1.2,
                        ls="--",
                        label="tuned Z_d",
                    )
                    ax_p.semilogx(
                        w,
                        np.degrees(np.angle(cont.Z_target)),
                        color="#888888",
                        lw=1.2,
                        ls="--",
                        label="tuned Z_d",
                    )
                what = (
                    "T_s -> 0 limit (impedance law)"
                    if p.architecture is Architecture.HYBRID
                    else "continuous"
                )
                ax_m.loglog(w, np.abs(cont.Z), color=c, lw=1.3, label=f"Z_r, {what}")
                ax_p.semilogx(
                    w, np.degrees(np.angle(cont.Z)), color=c, lw=1.3, label=f"Z_r, {what}"
                )
                if cont.band is not None:
                    ax_m.axvspan(*cont.band, color=c, alpha=0.08, lw=0)
            if samp is not None:
                sname = (
                    "Z_r, sampled (harmonic)"
                    if p.architecture is Architecture.HYBRID
                    else "Z_r, sampled"
                )
                ax_m.loglog(samp.omega, np.abs(samp.Z), color=c, lw=1.0, ls="--", label=sname)
                ax_p.semilogx(
                    samp.omega,
                    np.degrees(np.angle(samp.Z)),
                    color=c,
                    lw=1.0,
                    ls="--",
                    label=sname,
                )
            nyq = math.pi / p.scenario.control.sample_time
            for ax in (ax_m, ax_p):
                ax.axvline(nyq, color="#555555", lw=0.8, ls=":")
            ax_m.set_title(name)
            ax_p.set_ylim(-180.0, 180.0)
            ax_p.set_yticks(np.arange(-180.0, 181.0, 90.0))
            ax_p.set_xlabel("frequency omega (rad/s); dotted: pi/T_s")
            if j == 0:
                ax_m.set_ylabel("|Z| (N s/m)")
                ax_p.set_ylabel("phase of Z (deg)")
            ax_m.legend(loc="best", fontsize=7)
    return _major_ticks_only(fig)


def poles_figure(parts: Sequence[ArchitectureReport], scenario: Scenario) -> Figure:
    """Pole and eigenvalue maps of the tuned loops in contact (nominal environment)."""
    analysis = ScenarioAnalysis(scenario, tuple(p.analysis for p in parts))
    return pole_map_figure(analysis)


# ----------------------------------------------------------------------- maps


def map_figure(part: ArchitectureReport, data: ReportData) -> Figure:
    """Stability (and passivity) over environment stiffness x sample time, operating point
    marked (star) with the scenario's stiffness range at its ``T_s`` (bar)."""
    fig = stability_map_figure(part.map)
    ax = fig.axes[0]
    k0, T = data.operating_point
    k_lo, k_hi = data.stiffness_range
    with plt.rc_context(STYLE):
        (bar,) = ax.plot(
            [k_lo, k_hi],
            [T, T],
            color="#ffbf00",
            lw=3.0,
            solid_capstyle="butt",
            label="stiffness range at T_s",
        )
        (star,) = ax.plot(
            [k0],
            [T],
            marker="*",
            ms=14,
            color="#ffbf00",
            mec="black",
            mew=1.0,
            ls="none",
            label=f"operating point ({k0:.3g} N/m, {T * 1e3:.3g} ms)",
        )
        old = ax.get_legend()
        handles = list(old.legend_handles) if old is not None else []
        handles = [h for h in handles if isinstance(h, Line2D)]
        ax.legend(
            handles=[*handles, bar, star],
            loc="upper center",
            bbox_to_anchor=(0.5, -0.16),
            ncol=2,
            fontsize=7,
            frameon=False,
        )
        ax.set_xlabel("environment stiffness K_e (N/m)")
        ax.set_ylabel("sample time T_s (s)")
        ax.set_title(f"{part.architecture.value}, sampled loop in contact")
    return _major_ticks_only(fig)
