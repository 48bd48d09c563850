"""Figures of the linear analysis: Bode plot of rendered vs target impedance, pole maps.

They consume :class:`compliant.analysis.summary.ScenarioAnalysis` and compute
nothing but plot coordinates; each function returns a matplotlib ``Figure``
and never shows it (see :mod:`compliant.report.figures` for the style).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from compliant.analysis.summary import ScenarioAnalysis
from compliant.report.figures import STYLE, _fig, color, plt

__all__ = ["bode_figure", "pole_map_figure"]


def bode_figure(analysis: ScenarioAnalysis, title: str = "") -> Figure:
    """Magnitude and phase of the rendered ``Z_r`` (continuous and sampled) against ``Z_d``.

    Solid: continuous (ideal controller; the hybrid's is its ``T_s -> 0``
    limit, the impedance law); dashed: sampled (force held, up to Nyquist; the
    hybrid's is the fundamental of its periodic harmonic response); black: the
    target ``Z_d``. The matching band of each continuous curve is shaded in its
    colour.
    """
    with plt.rc_context(STYLE):
        fig, (ax_m, ax_p) = _fig(2, 1, (7.0, 5.5))
        target_drawn = False
        for res in analysis.feasible:
            name = res.architecture.value
            c = color(name)
            cont = res.continuous.rendered if res.continuous else None
            samp = res.sampled.rendered if res.sampled else None
            if cont is not None and not target_drawn:
                ax_m.loglog(
                    cont.omega, np.abs(cont.Z_target), color="black", lw=1.6, label="target Z_d"
                )
                ax_p.semilogx(
                    cont.omega,
                    np.degrees(np.angle(cont.Z_target)),
                    color="black",
                    lw=1.6,
                    label="target Z_d",
                )
                target_drawn = True
            hyb = res.architecture.value == "hybrid"
            for r, ls, what in (
                (cont, "-", "T_s -> 0 limit" if hyb else "continuous"),
                (samp, "--", "sampled, harmonic" if hyb else "sampled"),
            ):
                if r is None:
                    continue
                ax_m.loglog(r.omega, np.abs(r.Z), color=c, ls=ls, lw=1.0, label=f"{name}, {what}")
                ax_p.semilogx(
                    r.omega,
                    np.degrees(np.angle(r.Z)),
                    color=c,
                    ls=ls,
                    lw=1.0,
                    label=f"{name}, {what}",
                )
            if cont is not None and cont.band is not None:
                ax_m.axvspan(*cont.band, color=c, alpha=0.08)
        ax_m.set_ylabel("|Z| (N s/m)")
        ax_p.set_ylabel("phase of Z (deg)")
        ax_p.set_xlabel("frequency omega (rad/s)")
        ax_p.set_ylim(-180.0, 180.0)
        ax_p.set_yticks(np.arange(-180.0, 181.0, 45.0))
        ax_m.legend(loc="best", ncol=2)
        ax_m.set_title(
            title
            or f"{analysis.scenario.name}: rendered port impedance Z_r = F_ext / V (robot alone)",
            parse_math=False,  # a scenario name is text: "$" is no mathtext
        )
    return fig


def pole_map_figure(analysis: ScenarioAnalysis, title: str = "") -> Figure:
    """Continuous poles (s-plane), sampled eigenvalues (z-plane with the unit circle) and a
    zoom of the z-plane around the slowest eigenvalues (near ``z = 1`` at fast sampling)."""
    with plt.rc_context(STYLE):
        fig, (ax_s, ax_z, ax_zoom) = _fig(1, 3, (12.0, 4.2))
        slow: list[complex] = []
        for res in analysis.feasible:
            name = res.architecture.value
            c = color(name)
            if res.continuous is not None:
                p = res.continuous.poles
                ax_s.plot(p.real, p.imag, "x", color=c, ms=7, label=name)
            if res.sampled is not None:
                z = res.sampled.eigenvalues
                per = "" if res.sampled.period == 1 else f" (per {res.sampled.period} samples)"
                for ax in (ax_z, ax_zoom):
                    ax.plot(z.real, z.imag, "x", color=c, ms=7, label=name + per)
                slow.extend(z[np.abs(z) >= 0.5 * np.abs(z).max()])
        ax_s.axvline(0.0, color="black", lw=0.8)
        ax_s.set_xlabel("Re s (1/s)")
        ax_s.set_ylabel("Im s (rad/s)")
        ax_s.set_title("continuous closed loop in contact")
        theta = np.linspace(0.0, 2.0 * np.pi, 3601)
        for ax in (ax_z, ax_zoom):
            ax.plot(np.cos(theta), np.sin(theta), color="black", lw=0.8, label="unit circle")
            ax.set_xlabel("Re z")
            ax.set_ylabel("Im z")
        ax_z.set_aspect("equal", adjustable="datalim")
        ax_z.set_title("sampled closed loop in contact")
        if slow:
            zs = np.asarray(slow)
            half = max(float(np.ptp(zs.real)), float(np.ptp(zs.imag)), 1e-3) * 0.6
            cx, cy = float(np.mean([zs.real.min(), zs.real.max()])), 0.0
            ax_zoom.set_xlim(cx - half, cx + half)
            ax_zoom.set_ylim(cy - half, cy + half)
        ax_zoom.set_title("z-plane, slowest eigenvalues")
        for ax in (ax_s, ax_z):
            ax.legend(loc="best")
        if title:
            fig.suptitle(title, parse_math=False)
    return fig
