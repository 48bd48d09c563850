"""Forward-Euler stability limit of the virtual mass-spring-damper, in closed form.

Derived symbolically (Jury conditions of the Euler map) in
:func:`compliant.analysis.symbolic.euler_stability_bound`; the tests check this
closed form against that derivation and against brute-force eigenvalues. Kept
apart from :mod:`compliant.analysis.symbolic` so that a command needing only
the number does not import sympy or redo the derivation.
"""

from __future__ import annotations

import math


def euler_stability_limit(zeta: float) -> float:
    """Exact forward-Euler stability limit on ``omega_n T_s``.

    Parameters
    ----------
    zeta : float
        Damping ratio ``D_d / (2 sqrt(K_d M_d))``, ``>= 0``.

    Returns
    -------
    float
        ``2 zeta`` for ``zeta <= 1``; ``2 (zeta - sqrt(zeta^2 - 1))``
        (equivalently ``2 / (zeta + sqrt(zeta^2 - 1))``) for ``zeta > 1``.
        The explicit-Euler discretization is stable iff
        ``0 < omega_n T_s <`` this value. ``0`` for ``zeta = 0``.

    Raises
    ------
    ValueError
        Negative or non-finite ``zeta``.
    """
    z = float(zeta)
    if not math.isfinite(z) or z < 0:
        raise ValueError("zeta must be finite and >= 0")
    if z > 1.0:
        # numerically stable form of 2 (zeta - sqrt(zeta^2 - 1))
        return 2.0 / (z + math.sqrt(z * z - 1.0))
    return 2.0 * z
