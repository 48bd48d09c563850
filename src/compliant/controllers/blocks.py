"""Batched linear blocks: state-space matrices with named signals.

A :class:`LinearBlock` is ``q' = A q + B m, y = C q + D m`` (continuous) or
``q[k+1] = A q[k] + B m[k], y[k] = C q[k] + D m[k]`` (discrete, ``dt`` set).
Matrices may carry leading batch dimensions; :meth:`LinearBlock.statespace`
gives the python-control object of one unbatched block.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from compliant._lazy import deferred

if TYPE_CHECKING:
    import control
else:
    control = deferred("control")

#: What the sampled controller receives at every sample, in this order.
#: ``f`` is the raw measured force (``f_ext`` + bias + noise), ``v`` the
#: measured velocity (used only by ``velocity_estimate = "measured"``).
MEASUREMENTS = ("x", "v", "f", "x_d", "v_d", "a_d")

#: What the sensing block hands to a control law.
ESTIMATES = ("x_hat", "v_hat", "f_hat", "x_d", "v_d", "a_d")


@dataclass(frozen=True)
class LinearBlock:
    """Batched state space with named states, inputs and outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    dt: float | None = None

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(
            self.A.shape[:-2], self.B.shape[:-2], self.C.shape[:-2], self.D.shape[:-2]
        )

    def statespace(self, name: str | None = None) -> control.StateSpace:
        """The python-control ``StateSpace`` of an unbatched block."""
        if self.batch_shape:
            raise ValueError("statespace() needs an unbatched block; index the batch first")
        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            dt=0 if self.dt is None else self.dt,
            name=name,
            states=list(self.states) or None,
            inputs=list(self.inputs),
            outputs=list(self.outputs),
        )

    def broadcast(self, shape: tuple[int, ...]) -> LinearBlock:
        """The same block with every matrix broadcast to batch ``shape``."""

        def b(M: np.ndarray) -> np.ndarray:
            return np.broadcast_to(M, shape + M.shape[-2:]).copy()

        return LinearBlock(
            b(self.A),
            b(self.B),
            b(self.C),
            b(self.D),
            self.states,
            self.inputs,
            self.outputs,
            self.dt,
        )


def static(
    D: np.ndarray, inputs: tuple[str, ...], outputs: tuple[str, ...], dt: float | None = None
) -> LinearBlock:
    """A memoryless block ``y = D m``."""
    S = D.shape[:-2]
    return LinearBlock(
        np.zeros(S + (0, 0)),
        np.zeros(S + (0, D.shape[-1])),
        np.zeros(S + (D.shape[-2], 0)),
        D,
        (),
        inputs,
        outputs,
        dt,
    )


def series(first: LinearBlock, second: LinearBlock) -> LinearBlock:
    """``second`` driven by the outputs of ``first`` (signals matched by name).

    The state is ``[first states, second states]``. ``second``'s inputs must all
    be outputs of ``first``.
    """
    idx = [first.outputs.index(n) for n in second.inputs]
    S = np.broadcast_shapes(first.batch_shape, second.batch_shape)
    C1, D1 = first.C[..., idx, :], first.D[..., idx, :]
    A1, B1 = first.A, first.B
    A2, B2, C2, D2 = second.A, second.B, second.C, second.D
    n1, n2 = A1.shape[-1], A2.shape[-1]
    A = np.zeros(S + (n1 + n2, n1 + n2))
    A[..., :n1, :n1] = A1
    A[..., n1:, :n1] = B2 @ C1
    A[..., n1:, n1:] = A2
    B = _concat([B1, B2 @ D1], -2, S)
    C = _concat([D2 @ C1, C2], -1, S)
    D = np.broadcast_to(D2 @ D1, S + (second.D.shape[-2], first.D.shape[-1])).copy()
    return LinearBlock(
        A,
        B,
        C,
        D,
        first.states + second.states,
        first.inputs,
        second.outputs,
        first.dt if first.dt is not None else second.dt,
    )


def _concat(arrays: list[np.ndarray], axis: int, batch: tuple[int, ...]) -> np.ndarray:
    """Concatenate matrices after broadcasting their batch dimensions only."""
    return np.concatenate([np.broadcast_to(a, batch + a.shape[-2:]) for a in arrays], axis=axis)
