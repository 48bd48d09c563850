"""Heatmaps of stability/passivity maps and batch-simulation maps.

Figures consume result objects (:class:`compliant.analysis.maps.StabilityMap`,
:class:`compliant.analysis.maps.SimulationMap`) and draw them; they compute
no physics. Reference curves (a published boundary) come in computed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors as mcolors  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from compliant.analysis.maps import Axis, SimulationMap, StabilityMap  # noqa: E402
from compliant.report.figures import STYLE, _fig  # noqa: E402

STABLE_EDGE = {"colors": "black", "linewidths": 1.6, "linestyles": "solid"}
PASSIVE_EDGE = {"colors": "#2ca02c", "linewidths": 1.6, "linestyles": "dashed"}


@dataclass(frozen=True)
class ReferenceCurve:
    """A computed curve drawn over a map (e.g. a published boundary), in axis units."""

    label: str
    x: np.ndarray
    y: np.ndarray


#: Cells per axis a map figure draws at most: about its width in pixels. A
#: finer grid is drawn every k-th row and column (its CSV keeps every point),
#: so drawing the largest grid a sweep accepts costs less than computing it
#: (benchmarks/bench_csv.py).
MAX_CELLS = 300


def _every(n: int) -> int:
    return max(1, -(-n // MAX_CELLS))


def _thin(x: np.ndarray, y: np.ndarray, *grids: np.ndarray) -> tuple[np.ndarray, ...]:
    """``x``, ``y`` and ``(len(y), len(x))`` grids, every k-th point kept (last one too)."""
    ix = np.unique(np.r_[np.arange(0, len(x), _every(len(x))), len(x) - 1])
    iy = np.unique(np.r_[np.arange(0, len(y), _every(len(y))), len(y) - 1])
    return (x[ix], y[iy], *(np.asarray(g)[np.ix_(iy, ix)] for g in grids))


def _label(axis: Axis) -> str:
    return axis.key


def _scale(ax, axis: Axis, which: str) -> None:
    if axis.log:
        (ax.set_xscale if which == "x" else ax.set_yscale)("log")


def _value_norm(value: np.ndarray, center: float) -> mcolors.Normalize:
    finite = value[np.isfinite(value)]
    if finite.size == 0:
        return mcolors.Normalize(center - 1.0, center + 1.0)
    lo, hi = float(finite.min()), float(finite.max())
    span = max(hi - lo, 1e-12 * max(abs(center), 1.0))
    lo = min(lo, center - 1e-3 * span)
    hi = max(hi, center + 1e-3 * span)
    return mcolors.TwoSlopeNorm(vcenter=center, vmin=lo, vmax=hi)


def stability_map_figure(
    m: StabilityMap, title: str = "", reference: Sequence[ReferenceCurve] = ()
) -> Figure:
    """Heatmap of the spectral radius (or max real part), stable and passive edges drawn.

    Two axes: colour = the map's value, diverging at the stability threshold
    (1 for the radius per sample, 0 for the largest real part); black line =
    stable boundary, green dashed = passive boundary. One axis: the value
    against x with the stable and passive ranges shaded.
    """
    with matplotlib.rc_context(STYLE):
        fig, (ax,) = _fig(1, 1, (7.0, 5.0) if m.y is not None else (7.0, 4.0))
        value = np.asarray(m.value, float)
        name = "spectral radius per sample" if m.sampled else "largest real part of the poles (1/s)"
        handles = []
        if m.y is None:
            x = m.x.values
            ax.plot(x, value, color="#1f77b4", lw=1.2)
            ax.axhline(m.threshold, color="black", lw=0.8, ls=":")
            _shade(ax, x, m.stable, "#1f77b4", 0.12)
            handles.append(Line2D([], [], color="#1f77b4", lw=6, alpha=0.3, label="stable"))
            if m.passive is not None:
                _shade(ax, x, m.passive, "#2ca02c", 0.18)
                handles.append(Line2D([], [], color="#2ca02c", lw=6, alpha=0.4, label="passive"))
            ax.set_ylabel(name)
            _scale(ax, m.x, "x")
        else:
            stable_grid = np.asarray(m.stable)
            passive_grid = np.asarray(m.passive) if m.passive is not None else stable_grid
            x, y, value, stable_grid, passive_grid = _thin(
                m.x.values, m.y.values, value, stable_grid, passive_grid
            )
            mesh = ax.pcolormesh(
                x,
                y,
                value,
                shading="nearest",
                cmap="RdBu_r",
                norm=_value_norm(value, m.threshold),
                rasterized=True,
            )
            fig.colorbar(mesh, ax=ax, label=name)
            _scale(ax, m.x, "x")
            _scale(ax, m.y, "y")
            if _has_edge(stable_grid):
                ax.contour(x, y, stable_grid.astype(float), levels=[0.5], **STABLE_EDGE)
            handles.append(Line2D([], [], color="black", lw=1.6, label="stability boundary"))
            if m.passive is not None:
                if _has_edge(passive_grid):
                    ax.contour(x, y, passive_grid.astype(float), levels=[0.5], **PASSIVE_EDGE)
                handles.append(
                    Line2D([], [], color="#2ca02c", lw=1.6, ls="--", label="passivity boundary")
                )
            ax.set_ylabel(_label(m.y))
            ax.set_xlim(x.min(), x.max())
            ax.set_ylim(y.min(), y.max())
        for r in reference:
            (line,) = ax.plot(r.x, r.y, color="#ff7f0e", lw=1.2, ls=":", label=r.label)
            handles.append(line)
        ax.set_xlabel(_label(m.x))
        # "best" tests every mesh cell for overlap (minutes on a large grid) and
        # a heatmap has no empty corner anyway: a fixed place for two axes.
        ax.legend(handles=handles, loc="best" if m.y is None else "upper right")
        time = "sampled" if m.sampled else "continuous"
        ax.set_title(
            f"{title + ': ' if title else ''}{m.architecture.value}, {time}, in contact",
            parse_math=False,  # a scenario name is text: "$" is no mathtext
        )
    return fig


def simulation_map_figure(m: SimulationMap, title: str = "") -> Figure:
    """Peak contact force over the grid, the simulator's stable region outlined."""
    with matplotlib.rc_context(STYLE):
        fig, (ax,) = _fig(1, 1, (7.0, 5.0) if m.y is not None else (7.0, 4.0))
        peak = np.where(m.diverged, np.nan, np.asarray(m.peak_force, float))
        if m.y is None:
            x = m.x.values
            ax.plot(x, peak, color="#d62728", lw=1.2, label="peak |f_ext|")
            _shade(ax, x, m.stable, "#1f77b4", 0.12)
            ax.set_ylabel("peak |f_ext| (N)")
            _scale(ax, m.x, "x")
            ax.legend(
                handles=[
                    Line2D([], [], color="#d62728", label="peak |f_ext|"),
                    Line2D([], [], color="#1f77b4", lw=6, alpha=0.3, label="stable (simulated)"),
                ],
                loc="best",
            )
        else:
            x, y, peak, stable_grid = _thin(m.x.values, m.y.values, peak, np.asarray(m.stable))
            finite = peak[np.isfinite(peak) & (peak > 0)]
            norm = (
                mcolors.LogNorm(finite.min(), max(finite.max(), finite.min() * 1.01))
                if finite.size
                else None
            )
            cmap = matplotlib.colormaps["viridis"].with_extremes(bad="#bbbbbb")
            mesh = ax.pcolormesh(
                x,
                y,
                np.ma.masked_invalid(peak),
                shading="nearest",
                cmap=cmap,
                norm=norm,
                rasterized=True,
            )
            fig.colorbar(mesh, ax=ax, label="peak |f_ext| (N); grey: diverged")
            _scale(ax, m.x, "x")
            _scale(ax, m.y, "y")
            if _has_edge(stable_grid):
                ax.contour(x, y, stable_grid.astype(float), levels=[0.5], **STABLE_EDGE)
            ax.legend(
                handles=[
                    Line2D([], [], color="black", lw=1.6, label="stable (simulated) boundary")
                ],
                loc="upper right",  # not "best": it tests every mesh cell
            )
            ax.set_ylabel(_label(m.y))
        ax.set_xlabel(_label(m.x))
        ax.set_title(
            f"{title + ': ' if title else ''}{m.architecture.value}, simulated "
            f"{m.duration:g} s per point",
            parse_math=False,
        )
    return fig


def _has_edge(flags: np.ndarray) -> bool:
    f = np.asarray(flags, bool)
    return f.size > 0 and bool(f.any()) and not bool(f.all()) and min(f.shape) >= 2


def _shade(ax, x: np.ndarray, flags: np.ndarray, color: str, alpha: float) -> None:
    """Shade the runs of x where ``flags`` holds (edges halfway between samples)."""
    f = np.asarray(flags, bool)
    if not f.any():
        return
    mids = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
    i = 0
    while i < len(f):
        if f[i]:
            j = i
            while j + 1 < len(f) and f[j + 1]:
                j += 1
            ax.axvspan(mids[i], mids[j + 1], color=color, alpha=alpha, lw=0)
            i = j + 1
        else:
            i += 1
