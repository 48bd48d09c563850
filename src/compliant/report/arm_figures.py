"""Arm figures: per-axis distributions over the configuration set, the apparent-mass ellipsoid."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from compliant.analysis.arm import ArmProperties, unit
from compliant.analysis.workspace import WorkspaceMap
from compliant.models.arm import AXES
from compliant.report.figures import STYLE, _fig, color, plt


def distribution_figure(props: ArmProperties) -> Figure:
    """Histogram of the apparent mass (or inertia) per axis over the configuration set."""
    fig, axes = _fig(2, 3, (9.0, 5.0))
    m = props.over.apparent_mass
    for a, (ax, name) in enumerate(zip(axes, AXES, strict=True)):
        v = m[props.over.movable[:, a], a]
        if v.size == 0:
            ax.set_title(f"{name}: not movable")
            continue
        lo, hi = v.min(), v.max()
        bins = np.geomspace(lo, hi * (1 + 1e-9), 30) if hi > lo else 10
        ax.hist(v, bins=bins, color="#1f77b4")
        if hi > lo:
            ax.set_xscale("log")
        here = props.at.apparent_mass[0, a]
        if np.isfinite(here):
            ax.axvline(here, color="#d62728", label="at the configuration")
        ax.set_xlabel(f"apparent {'inertia' if a >= 3 else 'mass'} ({unit('apparent_mass', name)})")
        ax.set_title(f"{name}: median {np.median(v):.3g}")
    axes[0].set_ylabel("configurations")
    axes[3].set_ylabel("configurations")
    if np.isfinite(props.at.apparent_mass[0, 0]):
        axes[0].legend()
    fig.suptitle(
        f"{props.scenario.arm.name} at {props.scenario.arm.frame}: "
        f"{props.over.q.shape[0]} configurations ({props.scenario.configuration_source})"
    )
    return fig


def ellipsoid_figure(props: ArmProperties) -> Figure:
    """The translational apparent-mass ellipsoid at the configuration.

    Semi-axes along the eigenvectors of the translational block of
    ``J M^-1 J^T``, of length the apparent mass along each (``1 / lambda_i``,
    kg, rotation free); along those three directions the surface is the
    apparent mass exactly.
    """
    from compliant.models.arm import dynamics

    sc = props.scenario
    A = dynamics(sc.arm, sc.configuration, sc.axes_frame).A[0, :3, :3]
    w, V = np.linalg.eigh(A)
    radii = 1.0 / np.maximum(w, 1e-300)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = sphere * radii @ V.T
    with plt.rc_context(STYLE):
        fig = Figure(figsize=(6.0, 5.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
        ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], alpha=0.35, color="#1f77b4")
        for i in range(3):
            seg = np.outer([-radii[i], radii[i]], V[:, i])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="#d62728")
        r = float(radii.max())
        ax.set_xlim(-r, r)
        ax.set_ylim(-r, r)
        ax.set_zlim(-r, r)
        for lab, setter in zip("xyz", (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), strict=True):
            setter(f"{lab} ({sc.axes_frame.value}): kg")
        ax.set_title(
            f"apparent mass at {sc.arm.frame}: "
            + ", ".join(f"{x:.3g}" for x in sorted(radii))
            + " kg along the principal directions"
        )
    return fig


def workspace_figure(wmap: WorkspaceMap) -> Figure:
    """Per axis the distribution of the stiffness limit over the configurations."""
    fig, axes = _fig(2, 3, (9.0, 5.0))
    for ax, name in zip(axes, AXES, strict=True):
        ms = [m for m in wmap.maps if m.axis == name]
        if not ms:
            ax.set_title(f"{name}: {wmap.reasons.get(name, 'not evaluated')}"[:40])
            continue
        drawn = False
        for m in ms:
            v = m.stiffness_limit[m.valid]
            v = v[np.isfinite(v)]
            if v.size:
                drawn = True
                lo, hi = v.min(), v.max()
                bins = np.geomspace(lo, hi * 1.0001, 25) if hi > lo else 5
                ax.hist(
                    v,
                    bins=bins,
                    alpha=0.6,
                    label=m.architecture.value,
                    color=color(m.architecture.value),
                )
                if hi > lo:
                    ax.set_xscale("log")
            frac = float(m.stable[m.valid].mean()) if m.valid.any() else 0.0
            ax.set_title(f"{name}: stable at the gains {100 * frac:.0f} %")
        ax.set_xlabel(f"largest stable K_e ({'N/m' if name in ('x', 'y', 'z') else 'N m/rad'})")
        if drawn:
            ax.legend()
        else:
            ax.text(0.5, 0.5, "stable over 1..1e10", ha="center", transform=ax.transAxes)
    fig.suptitle(f"{wmap.scenario.name}: {wmap.reduction.q.shape[0]} configurations")
    return fig
