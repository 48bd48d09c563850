"""The environment of an arm scenario: a unilateral spring-damper along ``contact.axis``.

The contract of docs/arms.md: ``contact.axis`` points into the environment, and
every position along it (``environment.position``, ``reference``,
``simulation.initial_position``) is measured from the tool frame's position at
``configuration``, as ``x`` is in a 1-DOF scenario. Along that direction ``n``
(a unit 6-vector in world axes: a translation, or a rotation for ``rx ry rz``)

    x = n . e(q),   e(q) = [p(q) - p_0, log(R(q) R_0^T)]
    f_ext = -max(0, K_e (x - x_e) + D_e xdot)   while x > x_e, else 0

acts on the tool as the wrench ``f_ext n`` (physics.md section 1). The same
functions give the force the simulator's sensor measures at each sample and
the contact the linearised loop differentiates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba as nb
import numpy as np
import pinocchio as pin

from compliant.models.arm import ArmModel, AxesFrame
from compliant.models.parameters import ParameterError

_LWA = pin.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True, eq=False)
class Pose:
    """A tool pose: position (m, world) and rotation matrix (world from tool)."""

    p: np.ndarray
    R: np.ndarray


class FramePlacement:
    """``data.oMf[frame]`` for the last Pinocchio ``data`` asked for, looked up once per data.

    Pinocchio's ``data.oMf[i]`` is a reference into ``data`` (it follows every later
    kinematics call on it), and the lookup costs more than the arithmetic of a sample.
    One entry, a ``(data, placement)`` pair read and replaced as a whole.
    """

    __slots__ = ("frame", "_entry")

    def __init__(self, frame: int) -> None:
        self.frame = frame
        self._entry: tuple[Any, Any] = (None, None)

    def __call__(self, data: Any) -> Any:
        entry = self._entry
        if entry[0] is not data:
            entry = (data, data.oMf[self.frame])
            self._entry = entry
        return entry[1]


def pose_error(pose: Pose, ref: Pose) -> np.ndarray:
    """``e = [p - p_d, log(R R_d^T)]`` (6, world axes): the Franka example's pose error."""
    e = np.empty(6)
    e[:3] = pose.p - ref.p
    e[3:] = pin.log3(pose.R @ ref.R.T)
    return e


def offset_pose(base: Pose, offset: np.ndarray) -> Pose:
    """``base`` moved by the world-axes 6-vector ``offset`` (translation, then rotation vector)."""
    return Pose(base.p + offset[:3], pin.exp3(offset[3:]) @ base.R)


@dataclass(frozen=True, eq=False)
class ArmContact:
    """The surface along ``direction`` through ``origin + x_e n``.

    Parameters
    ----------
    arm : ArmModel
    direction : numpy.ndarray
        ``n`` (6, world axes, unit, one block zero): into the environment.
    origin_p, origin_R : numpy.ndarray
        The tool's position (m) and rotation at ``configuration``.
    position : float
        ``x_e`` (m or rad) from the tool at ``configuration``.
    stiffness, damping : float
        ``K_e`` (N/m or N m/rad) and ``D_e`` (N s/m or N m s/rad).
    """

    arm: ArmModel
    direction: np.ndarray
    origin_p: np.ndarray
    origin_R: np.ndarray
    position: float
    stiffness: float
    damping: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotational", bool(np.any(self.direction[3:] != 0.0)))
        object.__setattr__(
            self, "_n3", np.array(self.direction[3:] if self.rotational else self.direction[:3])
        )
        object.__setattr__(self, "_qp", q_pin_function(self.arm))
        object.__setattr__(self, "_R0T", np.ascontiguousarray(np.asarray(self.origin_R).T))
        object.__setattr__(self, "_c0", float(self._n3 @ self.origin_p))
        object.__setattr__(self, "_placement", FramePlacement(self.arm.frame_id))

    rotational: bool = field(init=False, default=False)
    _n3: Any = field(init=False, repr=False, default=None)
    _qp: Any = field(init=False, repr=False, default=None)
    _R0T: Any = field(init=False, repr=False, default=None)
    _c0: float = field(init=False, repr=False, default=0.0)
    _placement: Any = field(init=False, repr=False, default=None)

    def _along(self, oMf: Any) -> float:
        if self.rotational:
            return float(self._n3 @ pin.log3(oMf.rotation @ self._R0T))
        # n . (p - p_0), as n . p - n . p_0 (one small product per sample in the simulator).
        return float(self._n3.dot(oMf.translation)) - self._c0

    def coordinate(self, q: np.ndarray, data: Any) -> float:
        """``x = n . e(q)``: the tool along the axis from ``configuration`` (m or rad)."""
        pin.framesForwardKinematics(self.arm.model, data, self._qp(q))
        return self._along(self._placement(data))

    def kinematics(
        self, q: np.ndarray, v: np.ndarray, data: Any
    ) -> tuple[float, float, np.ndarray]:
        """``(x, xdot, J)``: ``xdot = n . (J v)``, ``J`` the world-axes tool Jacobian (6 x n)."""
        fid = self.arm.frame_id
        J = pin.computeFrameJacobian(self.arm.model, data, self._qp(q), fid, _LWA)
        if J.ndim == 1:  # Pinocchio's one-joint Jacobian is (6,)
            J = J.reshape(6, 1)
        oMf = self._placement(data)
        if self.rotational:
            return self._along(oMf), float(self.direction.dot(J).dot(v)), J
        x, xdot = _translation_state(J, oMf.translation, v, self.direction, self._c0)
        return x, xdot, J

    def state(self, q: np.ndarray, v: np.ndarray, data: Any) -> tuple[float, float]:
        """``(x, xdot)`` along the axis."""
        x, xdot, _ = self.kinematics(q, v, data)
        return x, xdot

    def force(self, x: float, xdot: float) -> float:
        """``f_ext`` along ``n`` (N or N m): negative while pressing."""
        if x <= self.position:
            return 0.0
        return -max(0.0, self.stiffness * (x - self.position) + self.damping * xdot)

    def engaged(self, x: float, xdot: float) -> bool:
        """Whether the contact pushes at ``(x, xdot)``: ``x > x_e`` and
        ``K_e (x - x_e) + D_e xdot > 0`` (:meth:`force` is then negative; the 1-DOF kernel's
        contact mode)."""
        return (
            x > self.position and self.stiffness * (x - self.position) + self.damping * xdot > 0.0
        )

    def wrench(self, q: np.ndarray, v: np.ndarray, data: Any) -> tuple[np.ndarray, float, float]:
        """The wrench on the tool (6, world), and ``(x, f_ext)`` along the axis."""
        x, xdot = self.state(q, v, data)
        f = self.force(x, xdot)
        return f * self.direction, x, f

    def joint_torque(self, q: np.ndarray, v: np.ndarray, data: Any) -> np.ndarray:
        """``J^T (f_ext n)``: the environment's generalized force (N m or N)."""
        w, _, _ = self.wrench(q, v, data)
        J = as_jacobian(
            pin.computeFrameJacobian(
                self.arm.model, data, self.arm.q_pin(q), self.arm.frame_id, pin.LOCAL_WORLD_ALIGNED
            )
        )
        return np.asarray(J.T @ w)


@nb.njit(cache=True)
def _translation_state(
    J: np.ndarray, p: np.ndarray, v: np.ndarray, n: np.ndarray, c0: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """``(n . p - c0, n . (J v))`` for a translational ``n``: a handful of products, compiled
    (numpy's per-call cost is most of it at this size; the simulator calls it every sample)."""
    x = n[0] * p[0] + n[1] * p[1] + n[2] * p[2] - c0
    xdot = 0.0
    for i in range(3):
        if n[i] != 0.0:
            acc = 0.0
            for j in range(J.shape[1]):
                acc += J[i, j] * v[j]
            xdot += n[i] * acc
    return x, xdot


def as_jacobian(J: Any) -> np.ndarray:
    """Pinocchio's Jacobian as ``(6, n)`` (it returns ``(6,)`` for a one-joint model)."""
    return np.asarray(J).reshape(6, -1)


def as_square(M: Any) -> np.ndarray:
    """Pinocchio's joint-space matrix as ``(n, n)`` (``(1, 1)`` for a one-joint model)."""
    a = np.asarray(M)
    n = int(round(math.sqrt(a.size)))
    return a.reshape(n, n)


def q_pin_function(arm: ArmModel) -> Any:
    """``arm.q_pin`` without its checks where it is the identity (no continuous joint)."""
    if int(arm.model.nq) == arm.n:
        return lambda q: q
    return arm.q_pin


def axis_direction(axis: int, sign: int, axes: AxesFrame, R0: np.ndarray) -> np.ndarray:
    """``n`` in world axes for axis ``axis`` (0..5) and ``sign``; tool axes frozen at ``R0``."""
    n = np.zeros(6)
    n[axis] = float(sign)
    if AxesFrame(axes) is AxesFrame.TOOL:
        n[:3] = R0 @ n[:3]
        n[3:] = R0 @ n[3:]
    return n


def move_along(
    arm: ArmModel, q0: np.ndarray, offset: np.ndarray, data: Any, tol: float = 1e-12
) -> np.ndarray:
    """The configuration near ``q0`` whose tool pose is ``q0``'s moved by ``offset`` (6, world).

    Newton's method on the pose error with the minimum-norm step ``J^+ e``
    (a redundant arm keeps ``q0``'s nullspace component to first order).

    Raises
    ------
    ParameterError
        When the tool cannot reach the moved pose from ``q0``.
    """
    model, fid = arm.model, arm.frame_id
    pin.framesForwardKinematics(model, data, arm.q_pin(q0))
    oMf = data.oMf[fid]
    target = offset_pose(Pose(oMf.translation.copy(), oMf.rotation.copy()), offset)
    q = np.array(q0, float)
    for _ in range(50):
        J = as_jacobian(
            pin.computeFrameJacobian(model, data, arm.q_pin(q), fid, pin.LOCAL_WORLD_ALIGNED)
        )
        oMf = data.oMf[fid]
        e = pose_error(Pose(oMf.translation, oMf.rotation), target)
        if np.max(np.abs(e)) < tol:
            return q
        q = q - np.linalg.lstsq(J, e, rcond=None)[0]
    raise ParameterError(
        f"simulation.initial_position: the tool cannot reach the start {offset.tolist()!r} "
        "(m, rad; world axes) from arm.configuration"
    )
