"""Passivity of the robot's interaction port ``(f_ext, v)`` for an architecture.

Which criterion gives each verdict:

- **continuous** (ideal controller): positive-realness of the port admittance
  ``Y_r = V / F_ext`` of the robot alone (poles plus a dense frequency test),
  exact for the LTI model.
- **sampled**, impedance on ideal torque hardware whose law uses only the
  sampled position (backward-difference velocity, no force feedback): the
  Colgate-Schenkel (1997) criterion ``D_r > required_damping`` for the discrete
  law ``H(z) = -U(z)/X(z)`` (delay, filters included): exact.
- **sampled**, every other case (admittance, force feedback, a measured
  velocity, a finite torque loop): no exact sampled-data criterion applies;
  the verdict is the positive-real test of the sampled port with the port
  force held over each sample and the displacement over that sample as the
  output (:func:`energy_port`: ``f_k (x[k+1] - x[k])`` is then exactly the
  energy delivered), labelled as such (``exact = False``): it is exact for
  piecewise-constant port forces, not for every continuous force.
  ``required_damping`` is then the smallest physical damping ``D_r`` that
  passes that test (bisection).

Everything is evaluated on state-space frequency responses (batched over
grids, stacked solves), never on transfer-function coefficients.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from compliant._lazy import deferred
from compliant.analysis.loops import port_model
from compliant.analysis.passivity import (
    PassivityResult,
    colgate_schenkel,
)
from compliant.controllers.base import architecture
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import Architecture, Interface, VelocityEstimate

if TYPE_CHECKING:
    import control
else:
    control = deferred("control")

EXACT_SAMPLED = "Colgate-Schenkel 1997 sampled-data criterion"
APPROX_SAMPLED = (
    "held-force energy test (positive-real test of the sampled port for a port force held "
    "over each sample; no exact sampled-data criterion applies)"
)
CONTINUOUS = "positive-real test of the port admittance (continuous, ideal controller)"


@dataclass(frozen=True)
class PortPassivity:
    """Passivity verdict of one port, with the method that produced it."""

    passive: bool
    method: str
    exact: bool
    required_damping: float | None
    margin: float
    critical_frequency: float
    note: str = ""

    @staticmethod
    def of(
        r: PassivityResult, method: str, exact: bool, required: float | None = None, note: str = ""
    ) -> PortPassivity:
        req = r.required_damping if required is None else required
        return PortPassivity(
            bool(r.passive),
            method,
            exact,
            req,
            float(r.margin),
            float(r.critical_frequency),
            note or r.note,
        )


def colgate_schenkel_applies(pb: ParameterBatch, arch: Architecture) -> str | None:
    """None if the exact criterion applies, else why not (one sentence)."""
    sc = pb.scenario
    if arch is not Architecture.IMPEDANCE:
        return (
            f"{arch.value} control feeds the sampled force back, which the Colgate-Schenkel "
            f"criterion (a law on sampled position only) does not cover"
        )
    if sc.control.force_feedback:
        return "inertia shaping feeds the sampled force back"
    if sc.control.velocity_estimate is VelocityEstimate.MEASURED:
        return "the law uses a measured velocity, not the sampled position"
    if sc.robot.interface is not Interface.TORQUE or sc.robot.torque_loop.bandwidth_hz > 0:
        return "a finite torque loop sits between the held command and the device"
    return None


def position_law(
    pb: ParameterBatch, arch: Architecture
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of ``H(z) = -U_cmd(z) / X(z)``, delay included, batched."""
    ctrl = architecture(arch).controller(pb, sampled=True)
    blk = ctrl.command_block(0)
    S = blk.batch_shape
    A, B, C, D = blk.A, -blk.B[..., :, 0:1], blk.C, -blk.D[..., :, 0:1]
    d = ctrl.delay_steps
    if d:
        # Append a d-sample delay line to the output: z^-d H(z).
        n = A.shape[-1]
        Ad = np.zeros(S + (n + d, n + d))
        Ad[..., :n, :n] = A
        Ad[..., n, :n] = C[..., 0, :]
        Bd = np.zeros(S + (n + d, 1))
        Bd[..., :n, :] = B
        Bd[..., n, :] = D[..., 0, :]
        for i in range(1, d):
            Ad[..., n + i, n + i - 1] = 1.0
        Cd = np.zeros(S + (1, n + d))
        Cd[..., 0, n + d - 1] = 1.0
        return Ad, Bd, Cd, np.zeros(S + (1, 1))
    return A, B, C, D


def _ss(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None
) -> control.StateSpace:
    return control.ss(A, B, C, D, dt=0 if dt is None else dt)


def continuous_passivity(pb: ParameterBatch, arch: Architecture | str) -> PortPassivity:
    """Continuous-time port passivity of one scenario (unbatched ``pb``)."""
    arch = Architecture(arch)
    ok, margin, w = _pr_test(*port_model(pb, arch, sampled=False), None, n_freq=4000)
    return PortPassivity(
        bool(ok),
        CONTINUOUS,
        True,
        None,
        float(margin),
        float(w),
        "" if ok else f"Re Y_r = {float(margin):.4g} < 0 at {float(w):.4g} rad/s",
    )


def sampled_passivity(pb: ParameterBatch, arch: Architecture | str) -> PortPassivity:
    """Sampled-data port passivity of one scenario, with the method used."""
    arch = Architecture(arch)
    T = float(pb.get("control.sample_time"))
    why = colgate_schenkel_applies(pb, arch)
    if why is None:
        H = _ss(*position_law(pb, arch), T)
        r = colgate_schenkel(H, float(pb.get("robot.damping")), sample_time=T)
        return PortPassivity.of(r, EXACT_SAMPLED, True)
    ok, margin, w = _pr_test(*energy_port(pb, arch), T, n_freq=4000)
    req = _required_damping_bisect(pb, arch)
    return PortPassivity(bool(ok), APPROX_SAMPLED, False, req, float(margin), float(w), why)


# ---------------------------------------------------------------- batched grids


def energy_port(
    pb: ParameterBatch, arch: Architecture
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sampled port with a held force in and ``(x[k+1] - x[k]) / T_s`` out.

    With the force ``f_k`` held over a sample, ``f_k (x[k+1] - x[k])`` is exactly
    the energy it delivers, so positive-realness of this map is passivity of the
    sampled port for piecewise-constant port forces (the velocity sampled at
    ``t_k`` is not a power pair with the held force).
    """
    A, B, _, _ = port_model(pb, arch, sampled=True)
    T = np.asarray(pb.get("control.sample_time"), float)[..., None, None]
    e0 = np.zeros(A.shape[-1])
    e0[0] = 1.0
    return A, B, (A[..., 0:1, :] - e0) / T, B[..., 0:1, :] / T


def _freq_response(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, s: np.ndarray
) -> np.ndarray:
    """SISO ``C (sI - A)^-1 B + D`` for every point and every ``s``: ``S + (F,)``.

    A frequency that hits a pole exactly gives ``inf``.
    """
    n = A.shape[-1]
    S = np.broadcast_shapes(A.shape[:-2], B.shape[:-2], C.shape[:-2], D.shape[:-2], s.shape[:-1])
    if n == 0:
        return np.broadcast_to(D[..., 0, 0][..., None], S + s.shape[-1:]).astype(complex)
    M = s[..., :, None, None] * np.eye(n) - A[..., None, :, :]
    rhs = np.broadcast_to(B[..., None, :, :], S + (s.shape[-1], n, 1)).astype(complex)
    try:
        x = np.linalg.solve(M, rhs)
    except np.linalg.LinAlgError:
        # A grid frequency sits exactly on a pole (e.g. z = 1 of a free mass):
        # evaluate there with the pseudo-inverse and mark it infinite.
        x = np.linalg.pinv(M) @ rhs
        singular = np.abs(np.linalg.det(M)) == 0
        x = np.where(singular[..., None, None], np.inf, x)
    return (C[..., None, :, :] @ x)[..., 0, 0] + D[..., None, 0, 0]


def _grid(A: np.ndarray, T: float | np.ndarray | None, n_freq: int) -> np.ndarray:
    """Frequencies for the positive-real test: ``s = jw`` or ``z = e^{jwT}``."""
    if T is not None:
        # 0 < wT <= pi: geometric near 0 (slow modes), uniform up to Nyquist.
        wT = np.unique(
            np.concatenate(
                [
                    np.geomspace(1e-7 * np.pi, np.pi, n_freq // 2),
                    np.linspace(np.pi / n_freq, np.pi, n_freq // 2),
                ]
            )
        )
        return np.exp(1j * wT)
    eig = np.linalg.eigvals(A)
    mags = np.abs(eig[np.abs(eig) > 0])
    lo = max(float(mags.min()) * 1e-4, 1e-6) if mags.size else 1e-3
    hi = float(mags.max()) * 1e4 if mags.size else 1e3
    return 1j * np.geomspace(lo, hi, n_freq)


def _pr_test(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    T: float | np.ndarray | None,
    n_freq: int = 800,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positive-real test of batched SISO ports: ``(ok, min Re G, where)``.

    Poles in the closed left half plane (unit disc when sampled, ``T`` set),
    and ``Re G >= -(1e-9 |G| + 1e-12 median|G|)`` on the grid (the tolerance of
    :mod:`compliant.analysis.passivity`). State space is evaluated directly:
    no transfer-function coefficients, whose rounding can misplace a zero at
    the origin.
    """
    eig = np.linalg.eigvals(A)
    if T is not None:
        poles_ok = np.abs(eig).max(axis=-1) <= 1.0 + 1e-9
    else:
        scale = np.abs(eig).max(axis=-1)
        poles_ok = eig.real.max(axis=-1) <= 1e-9 * np.maximum(scale, 1.0)
    s = _grid(A, T, n_freq)
    G = _freq_response(A, B, C, D, np.broadcast_to(s, A.shape[:-2] + s.shape))
    mag = np.abs(G)
    finite = np.isfinite(G)
    floor = 1e-12 * np.median(np.where(finite, mag, 0.0), axis=-1, keepdims=True)
    re = np.where(finite, np.real(G), np.inf)
    ok = np.all((re >= -(1e-9 * mag + floor)) | ~finite, axis=-1)
    i = np.argmin(re, axis=-1)
    w = np.angle(s)[i] / np.asarray(T, float) if T is not None else s.imag[i]
    return poles_ok & ok, np.take_along_axis(re, i[..., None], -1)[..., 0], w


def passive_flags(
    pb: ParameterBatch, arch: Architecture | str, sampled: bool, n_freq: int = 800
) -> np.ndarray:
    """Port passivity over a whole batch (shape ``pb.shape``), same methods as above."""
    arch = Architecture(arch)
    if sampled and colgate_schenkel_applies(pb, arch) is None:
        req = required_damping(pb, arch, n_freq=n_freq)
        Dr = np.broadcast_to(np.asarray(pb.get("robot.damping"), float), req.shape)
        return Dr > req
    if sampled:
        ok, _, _ = _pr_test(
            *energy_port(pb, arch), np.asarray(pb.get("control.sample_time")), n_freq
        )
    else:
        ok, _, _ = _pr_test(*port_model(pb, arch, sampled=False), None, n_freq)
    return ok


def required_damping(
    pb: ParameterBatch, arch: Architecture | str, n_freq: int = 2000
) -> np.ndarray:
    """Colgate-Schenkel required physical damping over a batch (N s/m).

    ``sup_w (T/2) Re{(1 - e^{-jwT}) H(e^{jwT})} / (1 - cos wT)`` on a grid of
    ``0 < w T <= pi`` (the ``w -> 0`` end by its limit at the first grid
    point); infinity where ``H`` is unstable or has negative static stiffness
    (see :func:`compliant.analysis.passivity.colgate_schenkel`). Only where the
    criterion applies (:func:`colgate_schenkel_applies`).
    """
    arch = Architecture(arch)
    why = colgate_schenkel_applies(pb, arch)
    if why is not None:
        raise ValueError(why)
    A, B, C, D = position_law(pb, arch)
    S = np.broadcast_shapes(A.shape[:-2], np.shape(pb.get("control.sample_time")))
    A, B, C, D = (np.broadcast_to(M, S + M.shape[-2:]) for M in (A, B, C, D))
    T = np.broadcast_to(np.asarray(pb.get("control.sample_time"), float), S)
    wT = np.linspace(np.pi / n_freq, np.pi, n_freq)
    z = np.exp(1j * wT)
    H = _freq_response(A, B, C, D, np.broadcast_to(z, S + z.shape))
    rhs = 0.5 * T[..., None] * np.real((1.0 - np.conj(z)) * H) / (1.0 - np.cos(wT))
    req = rhs.max(axis=-1)
    if A.shape[-1]:
        unstable = (np.abs(np.linalg.eigvals(A)) > 1.0 + 1e-12).any(axis=-1)
    else:
        unstable = np.zeros(S, bool)
    H1 = _freq_response(A, B, C, D, np.ones(S + (1,), complex))[..., 0].real
    return np.where(unstable | (H1 < 0), np.inf, req)


def _required_damping_bisect(
    pb: ParameterBatch, arch: Architecture, iters: int = 40
) -> float | None:
    """Smallest ``D_r`` passing the discrete-equivalent test (None if none <= 1e6 N s/m)."""

    def ok(Dr: float) -> bool:
        p = ParameterBatch(pb.scenario, {**pb.overrides, "robot.damping": np.asarray(Dr)})
        return bool(passive_flags(p, arch, sampled=True))

    hi = max(float(pb.get("robot.damping")), 1.0)
    while not ok(hi):
        hi *= 4.0
        if hi > 1e6:
            return None
    lo = 0.0
    if ok(lo):
        return 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-6 * hi:
            break
    return hi
