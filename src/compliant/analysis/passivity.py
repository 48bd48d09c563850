"""Passivity tests for robot interaction ports.

Conventions (``/work/shared/design/physics.md`` section 1): ``x`` is positive
into the environment, ``f_ext`` is the force the environment exerts **on the
robot**, and the power pair is ``(f_ext, v)``.  A port is passive when the
energy delivered into it, ``integral of f_ext * v dt``, is bounded below by
``-E0`` for every input.

Four tests are provided:

* :func:`colgate_schenkel` -- the exact sampled-data criterion of Colgate and
  Schenkel (1997) for a mass-damper device driven through a zero-order hold
  by a discrete law acting on the sampled position.
* :func:`positive_real` -- the continuous-time positive-real test of a port
  impedance or admittance (proper or improper rational function).
* :func:`discrete_positive_real` -- the same test on the unit circle.
* :func:`lmi_passive` -- a thin wrapper over :func:`control.ispassive`
  (KYP lemma as an LMI, needs ``cvxopt``) for cross-checking.

All functions are pure numerics: they print nothing and emit no warnings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize_scalar

from compliant._lazy import deferred

if TYPE_CHECKING:
    import control
else:
    control = deferred("control")

__all__ = [
    "PassivityResult",
    "colgate_schenkel",
    "positive_real",
    "discrete_positive_real",
    "lmi_passive",
]

#: Relative tolerance of the "Re G >= 0" test: a frequency passes when
#: ``Re G >= -(PR_RTOL * |G| + PR_RTOL * 1e-3 * median|G|)``.  It absorbs the
#: rounding of lossless ports (``Re G == 0`` exactly, e.g. ``M s + K/s``),
#: whose computed real part is ``O(1e-16 |G|)``.
PR_RTOL = 1e-9

#: Relative tolerance used to decide whether a pole lies on the stability
#: boundary (imaginary axis or unit circle) and whether a pole and a zero
#: cancel.
_ROOT_RTOL = 1e-9

#: Relative distance under which two boundary poles count as one repeated pole.
_MULT_RTOL = 1e-6

#: Relative tolerance on the imaginary part of a boundary-pole residue.
_RESIDUE_RTOL = 1e-6

_CS_METHOD = "Colgate-Schenkel 1997 sampled-data criterion"
_PR_METHOD = "positive-real frequency test"
_DPR_METHOD = "discrete positive-real frequency test (unit circle)"


@dataclass(frozen=True)
class PassivityResult:
    """Outcome of a passivity test.

    Attributes
    ----------
    passive : bool
        Verdict of the test.
    method : str
        Short human name of the criterion that produced the verdict.
    margin : float
        For the frequency tests: minimum over frequency of ``Re G`` (units of
        the port function: N s/m for an impedance, m/(N s) for an
        admittance).  For the sampled-data criterion: physical damping minus
        required damping, N s/m.  ``-inf`` where no finite value exists.
    critical_frequency : float
        Frequency where the margin is attained, rad/s (``inf`` for the
        ``omega -> infinity`` limit).
    required_damping : float or None
        Physical damping the device needs, N s/m (sampled criterion only;
        ``inf`` when no finite damping makes the port passive).
    note : str
        Empty, or a sentence explaining the verdict.
    """

    passive: bool
    method: str
    margin: float
    critical_frequency: float
    required_damping: float | None = None
    note: str = ""


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def _trim(p: np.ndarray) -> np.ndarray:
    """Strip exact leading zeros of a descending coefficient array."""
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p)
    if nz.size == 0:
        return np.array([0.0])
    return p[nz[0] :].copy()


def _num_den(sys) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (descending powers) of a SISO LTI system."""
    if isinstance(sys, control.StateSpace):
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ValueError("a SISO system is required")
        d_gain = float(np.asarray(sys.D)[0, 0])
        if sys.nstates == 0:
            return np.array([d_gain]), np.array([1.0])
        tf = control.ss2tf(sys)
        num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float)).copy()
        den = _trim(tf.den[0][0])
        if num.size == den.size:
            # ss2tf may leave rounding noise in the leading coefficient;
            # it is exactly D * den[0] since G(inf) = D.
            num[0] = d_gain * den[0]
        return _trim(num), den
    if isinstance(sys, control.TransferFunction):
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ValueError("a SISO system is required")
        num = _trim(sys.num[0][0])
        den = _trim(sys.den[0][0])
        if den.size == 1 and den[0] == 0.0:
            raise ValueError("the denominator is identically zero")
        return num, den
    raise TypeError(f"expected a python-control TransferFunction or StateSpace, got {type(sys)!r}")


def _cancel_origin(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cancel common exact roots at the origin (common trailing zeros)."""
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
    return num, den


def _cancel_roots(
    zeros: np.ndarray, poles: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Remove pole-zero pairs that coincide to ``_ROOT_RTOL`` (greedy)."""
    remaining = list(zeros)
    kept_poles = []
    for p in poles:
        if remaining:
            dist = np.abs(np.asarray(remaining) - p)
            i = int(np.argmin(dist))
            if dist[i] <= _ROOT_RTOL * max(abs(p), scale):
                remaining.pop(i)
                continue
        kept_poles.append(p)
    return np.asarray(remaining, dtype=complex), np.asarray(kept_poles, dtype=complex)


def _roots(p: np.ndarray) -> np.ndarray:
    if p.size <= 1:
        return np.zeros(0, dtype=complex)
    return np.roots(p).astype(complex)


def _root_scale(*root_sets: np.ndarray, default: float = 1.0) -> float:
    mags = np.concatenate([np.abs(r) for r in root_sets] + [np.zeros(0)])
    mags = mags[mags > 0]
    return float(mags.max()) if mags.size else default


def _residue(p: complex, gain: float, zeros: np.ndarray, poles: np.ndarray) -> complex:
    """Residue of ``gain * prod(s - z) / prod(s - q)`` at the simple pole ``p``."""
    others = poles[np.abs(poles - p) > 0]
    # remove exactly one copy of p (itself)
    idx = np.flatnonzero(np.abs(poles - p) == 0)
    if idx.size > 1:
        others = np.concatenate([others, poles[idx[1:]]])
    return complex(gain * np.prod(p - zeros) / np.prod(p - others))


def _local_extrema(values: np.ndarray, largest: bool, count: int = 6) -> np.ndarray:
    """Indices of the ``count`` best local maxima (or minima) of a sampled curve."""
    v = values if largest else -values
    n = v.size
    if n < 3:
        return np.arange(n)
    left = np.concatenate([[-np.inf], v[:-1]])
    right = np.concatenate([v[1:], [-np.inf]])
    idx = np.flatnonzero((v >= left) & (v >= right))
    idx = idx[np.argsort(v[idx])[::-1]]
    return idx[:count]


def _refine(func, grid: np.ndarray, values: np.ndarray, largest: bool) -> tuple[float, float]:
    """Refine the extremum of ``func`` sampled on ``grid`` (sorted ascending).

    Returns ``(argument, value)`` of the best point found, grid included.
    ``scipy.optimize.minimize_scalar`` (bounded Brent) is run between the
    neighbours of the best few local extrema of the grid.
    """
    sign = -1.0 if largest else 1.0
    best_i = int(np.argmax(values) if largest else np.argmin(values))
    best_x, best_v = float(grid[best_i]), float(values[best_i])
    for i in _local_extrema(values, largest):
        lo = grid[max(i - 1, 0)]
        hi = grid[min(i + 1, grid.size - 1)]
        if not hi > lo:
            continue

        # Optimise over t in [0, 1] mapped onto [lo, hi]: fminbound's
        # tolerance is sqrt(eps) |x| + xatol/3, so working in the bracket's
        # own coordinate keeps the resolution relative to its width (narrow
        # resonant peaks far from the origin).
        def obj(t, lo=lo, hi=hi):
            val = func(np.array([lo + t * (hi - lo)]))[0]
            return sign * val if np.isfinite(val) else np.inf

        res = minimize_scalar(obj, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-12})
        if not np.isfinite(res.fun):
            continue
        res_x = lo + float(res.x) * (hi - lo)
        val = float(sign * res.fun)
        # accept only a real improvement, not rounding noise, so that a flat
        # supremum (e.g. attained at an end point) keeps the grid location
        gain = (val - best_v) if largest else (best_v - val)
        if gain > 8.0 * np.finfo(float).eps * max(abs(best_v), abs(val)):
            best_x, best_v = res_x, val
    return best_x, best_v


def _discrete_T(sys, sample_time: float | None) -> tuple[float, bool]:
    """Sample time of a discrete-time system; second item: dt was unspecified."""
    dt = sys.dt
    if dt is True or dt is None:
        if sample_time is None:
            if dt is None:
                raise ValueError(
                    "the system has no timebase (dt=None); give sample_time or build it with dt=T"
                )
            return 1.0, True
        T = float(sample_time)
    elif dt == 0:
        raise ValueError("a discrete-time system is required (dt > 0), got a continuous one")
    else:
        T = float(dt)
        if sample_time is not None and not math.isclose(float(sample_time), T, rel_tol=1e-12):
            raise ValueError(f"sample_time={sample_time} contradicts the system's dt={T}")
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"sample time must be positive and finite, got {T}")
    return T, False


# ---------------------------------------------------------------------------
# Colgate & Schenkel (1997)
# ---------------------------------------------------------------------------


def _cs_polynomials(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, int]:
    """Polynomial ``S`` with ``Re S(e^{jθ}) e^{-jnθ} = W(e^{jθ}) / (e^{jθ} - 1)``.

    With ``H = N/D``, ``n = deg D`` and ``W(z) = N(z) D(1/z) - z N(1/z) D(z)``,
    the Colgate-Schenkel right-hand side is

        (T/2) Re{(1 - e^{-jθ}) H(e^{jθ})} / (1 - cos θ)
            = -(T/2) [W(z) / (z - 1)] / |D(z)|^2,     z = e^{jθ}.

    Derivation: on the unit circle conj(z) = 1/z, so 2 Re G(z) = G(z) + G(1/z)
    for G = (1 - 1/z) H; this equals (z - 1) W(z) / (z |D|^2), and
    1 - cos θ = -(z - 1)^2 / (2 z).  W(1) = 0 identically, so the factor
    (z - 1) divides exactly and the 0/0 at ω = 0 disappears analytically
    (the limit is (T/2)(H(1) - 2 H'(1))).  ``z^n W(z)`` is the ordinary
    polynomial ``P = N * rev(D) - z * rev(N) * D`` (N padded to degree n);
    ``S = P / (z - 1)`` by synthetic division (cumulative sums).
    """
    n = den.size - 1
    num_p = np.concatenate([np.zeros(den.size - num.size), num])
    p = np.polysub(
        np.polymul(num_p, den[::-1]), np.polymul(np.polymul(num_p[::-1], den), [1.0, 0.0])
    )
    p = np.concatenate([np.zeros(2 * n + 2 - p.size), p])  # fixed length 2n+2
    s = np.cumsum(p)[:-1]  # quotient of p / (z - 1); remainder p(1) == 0
    return s, n


#: Below this θ = ωT (rad) the right-hand side is evaluated from the
#: deflated polynomial (no 0/0); above it, directly from H, which is more
#: accurate near lightly damped poles (the deflated form cancels there).
_CS_THETA_SWITCH = 0.1


def _cs_rhs_factory(num: np.ndarray, den: np.ndarray, T: float):
    """Vectorised right-hand side of the Colgate-Schenkel criterion, N s/m."""
    s_poly, n = _cs_polynomials(num, den)

    def rhs(theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        z = np.exp(1j * theta)
        with np.errstate(all="ignore"):
            # small θ: -(T/2) Re{S(z) z^-n} / |D(z)|^2 (see _cs_polynomials)
            w = np.real(np.polyval(s_poly, z) * z ** (-n))
            small = -(T / 2.0) * w / np.abs(np.polyval(den, z)) ** 2
            # direct: (1 - e^{-jθ}) = 2j sin(θ/2) e^{-jθ/2}, 1 - cos θ = 2 sin^2(θ/2)
            h = np.polyval(num, z) / np.polyval(den, z)
            half = theta / 2.0
            direct = (T / 2.0) * np.real(1j * np.exp(-1j * half) * h) / np.sin(half)
        return np.where(theta < _CS_THETA_SWITCH, small, direct)

    return rhs


def colgate_schenkel(
    H, damping: float, sample_time: float | None = None, n_points: int = 4096
) -> PassivityResult:
    r"""Sampled-data passivity of a mass-damper device rendering ``H(z)``.

    Colgate & Schenkel (1997), "Passivity of a class of sampled-data
    systems: application to haptic interfaces", J. Robotic Systems 14(1),
    37-47, main theorem (the passivity condition for a mass ``m`` with
    physical damping ``b`` driven through a zero-order hold by a discrete
    law acting on the sampled position): the port ``(f_ext, v)`` is passive
    iff

    .. math:: b > \frac{T}{2}\,\frac{\operatorname{Re}\{(1 - e^{-j\omega T})
              H(e^{j\omega T})\}}{1 - \cos\omega T},
              \qquad 0 \le \omega \le \pi/T .

    The mass ``m`` does not enter.  The actuator force on the device is
    ``u_k = -H(z) x_k``; a virtual wall is ``H(z) = K + B (z - 1)/(T z)``
    and gives the closed form ``b > K T/2 + B``.

    Parameters
    ----------
    H : control.TransferFunction or control.StateSpace
        Discrete-time SISO virtual environment, position (m) to force (N),
        proper (causal).  ``H.dt`` is the sample time ``T`` in s.
    damping : float
        Physical damping ``b`` of the device, N s/m.
    sample_time : float, optional
        Sample time ``T`` in s; required when ``H.dt`` is ``True`` or
        ``None``, must agree with ``H.dt`` otherwise.
    n_points : int, optional
        Size of the uniform frequency grid on ``[0, π/T]`` (extra points are
        clustered near the angles of lightly damped poles of ``H``).

    Returns
    -------
    PassivityResult
        ``required_damping`` is the supremum of the right-hand side (N s/m),
        ``margin = damping - required_damping`` (N s/m) and
        ``critical_frequency`` the ω (rad/s) where the supremum is attained.

    Notes
    -----
    * ``passive`` is ``damping > required_damping`` (strict, as in the
      theorem).  A tie is reported as not passive; when the two agree to
      ``1e-9`` relative a note says the case is marginal (lossless at best),
      so rounding may decide it.
    * The 0/0 at ω = 0 is removed analytically (see ``_cs_polynomials``;
      used for ωT < 0.1, the direct formula above), so ω = 0 and ω = π/T
      are both on the grid; the best grid maxima are refined with bounded
      Brent iterations.  The equation is the theorem as quoted in
      ``physics.md`` §3; its number in the paper was not checked.
    * Conditions outside the frequency inequality, which the inequality
      alone does not capture: the theorem is stated for a stable ``H``; a
      pole on or outside the unit circle is reported as not passive with
      ``required_damping = inf`` (an unstable ``H`` feeds growing force
      into the port, and near a simple unit-circle pole the right-hand side
      is unbounded for a generic residue).  The static stiffness ``H(1)`` must
      be non-negative.  ``H(1) < 0`` is a negative spring: moving the device
      slowly over a long distance extracts energy ``|H(1)| x^2 / 2`` while
      the damper dissipates ``b x^2 / t -> 0``, so no finite ``b``
      suffices (the frequency inequality alone would accept it; it is the
      residue condition of the integrator ``x = v/s`` at ω = 0, the
      sampled analogue of ``K >= 0`` in ``Z = D + K/s``).
    """
    T, unspecified = _discrete_T(H, sample_time)
    if unspecified:
        raise ValueError("H.dt is True: give sample_time (s) so that damping has physical units")
    if n_points < 16:
        raise ValueError("n_points must be at least 16")
    b = float(damping)
    if not math.isfinite(b):
        raise ValueError("damping must be finite")

    num, den = _num_den(H)
    num, den = _cancel_origin(num, den)
    if num.size > den.size:
        raise ValueError("H must be proper (causal): numerator degree exceeds denominator degree")
    nyquist = math.pi / T

    if num.size == 1 and num[0] == 0.0:
        # H == 0: bare mass-damper, RHS == 0 at every frequency.
        return _cs_result(b, 0.0, 0.0, "")

    zeros, poles = _cancel_roots(_roots(num), _roots(den), 1.0)
    bad = poles[np.abs(poles) >= 1.0 - _ROOT_RTOL]
    if bad.size:
        p = bad[np.argmax(np.abs(bad))]
        where = "on" if abs(abs(p) - 1.0) <= _ROOT_RTOL else "outside"
        return PassivityResult(
            passive=False,
            method=_CS_METHOD,
            margin=-math.inf,
            critical_frequency=abs(float(np.angle(p))) / T,
            required_damping=math.inf,
            note=(
                f"H has a pole {where} the unit circle (|z| = {abs(p):.6g}); the criterion "
                "is stated for a stable H, so this is reported as not passive for any damping."
            ),
        )

    # Static stiffness H(1) (N/m) must be >= 0 (see Notes).
    h1 = float(np.real(np.polyval(num, 1.0) / np.polyval(den, 1.0)))
    h1_scale = float(np.sum(np.abs(num)) / abs(np.polyval(den, 1.0)))
    if h1 < -PR_RTOL * h1_scale:
        return PassivityResult(
            passive=False,
            method=_CS_METHOD,
            margin=-math.inf,
            critical_frequency=0.0,
            required_damping=math.inf,
            note=(
                f"H(1) = {h1:.6g} N/m is a negative static stiffness: energy can be extracted "
                "quasi-statically whatever the physical damping."
            ),
        )

    rhs = _cs_rhs_factory(num, den, T)

    # Dense grid in θ = ω T on [0, π], both ends inclusive, plus points
    # clustered around the angles of lightly damped poles of H (resonant peaks).
    theta = [np.linspace(0.0, math.pi, int(n_points))]
    for p in poles:
        r = abs(p)
        if r > 0.5:
            width = max(1.0 - r, 1e-9)
            phi = abs(float(np.angle(p)))
            theta.append(phi + width * np.linspace(-20.0, 20.0, 161))
    grid = np.unique(np.clip(np.concatenate(theta), 0.0, math.pi))
    values = rhs(grid)
    finite = np.isfinite(values)
    grid, values = grid[finite], values[finite]

    theta_star, required = _refine(rhs, grid, values, largest=True)
    return _cs_result(b, float(required), theta_star / T, "", nyquist=nyquist)


def _cs_result(b: float, required: float, omega_c: float, note: str, nyquist: float | None = None):
    margin = b - required
    if not note and abs(margin) <= 1e-9 * max(abs(required), abs(b), 1e-300):
        note = (
            "Physical damping equals the required damping to rounding: the case is marginal "
            "(lossless at best); ties are reported as not passive."
        )
    if nyquist is not None:
        omega_c = min(max(omega_c, 0.0), nyquist)
    return PassivityResult(
        passive=bool(b > required),
        method=_CS_METHOD,
        margin=float(margin),
        critical_frequency=float(omega_c),
        required_damping=float(required),
        note=note,
    )


# ---------------------------------------------------------------------------
# positive-real tests
# ---------------------------------------------------------------------------


def _tolerance_ok(re: np.ndarray, mag: np.ndarray, floor: float) -> np.ndarray:
    return re >= -(PR_RTOL * mag + floor)


def _finish_pr(
    method: str,
    problems: list[str],
    freqs: np.ndarray,
    vals: np.ndarray,
    extra: list[tuple[float, complex]],
) -> PassivityResult:
    """Combine structural checks and sampled ``G`` values into a result."""
    mag = np.abs(vals)
    floor = PR_RTOL * 1e-3 * float(np.median(mag)) if mag.size else 0.0
    all_f = np.concatenate([freqs, [f for f, _ in extra]])
    all_v = np.concatenate([vals, np.array([v for _, v in extra], dtype=complex)])
    all_re = np.real(all_v)
    ok = _tolerance_ok(all_re, np.abs(all_v), floor)
    i = int(np.argmin(all_re))
    margin, w_c = float(all_re[i]), float(all_f[i])
    if not np.all(ok):
        j = int(np.argmin(np.where(ok, np.inf, all_re)))
        problems.append(f"Re G = {all_re[j]:.6g} < 0 at ω = {all_f[j]:.6g} rad/s")
    passive = not problems
    note = ""
    if problems:
        note = "Not positive real: " + "; ".join(problems) + "."
    elif margin < 0:
        note = (
            f"Minimum Re G = {margin:.3g} is negative only within the relative "
            f"tolerance {PR_RTOL:g}."
        )
    return PassivityResult(
        passive=passive,
        method=method,
        margin=margin,
        critical_frequency=w_c,
        required_damping=None,
        note=note,
    )


def positive_real(sys, omega=None) -> PassivityResult:
    """Positive-real test of a continuous-time SISO port function.

    The same test serves an impedance ``Z = F_ext/V`` (N s/m) and an
    admittance ``Y = V/F_ext`` (m/(N s)).  A real rational ``G`` is positive
    real iff (Anderson & Vongpanitlerd 1973, *Network Analysis and
    Synthesis*, Thm 2.7.2; Khalil 2002, *Nonlinear Systems*, Lemma 6.1 for
    the proper case):

    1. ``G`` has no pole in ``Re s > 0``;
    2. poles on the imaginary axis, including ``s = inf``, are simple with
       real positive residue (at infinity: ``lim G(s)/s > 0``; hence the
       relative degree is -1, 0 or 1);
    3. ``Re G(jω) >= 0`` for every real ω that is not a pole.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous-time SISO system.  Improper transfer functions (numerator
        degree above denominator degree, e.g. ``Z = (M s^2 + D s + K)/s``)
        are accepted and evaluated directly from their polynomials.
    omega : array_like, optional
        Frequencies (rad/s) to evaluate instead of the automatic grid.  The
        automatic grid is logarithmic, spans three decades beyond the
        smallest and largest pole/zero magnitude, and adds points around
        lightly damped poles and zeros.  In both cases the ω = 0 and
        ω -> inf limits are added where finite and the minimum is refined.

    Returns
    -------
    PassivityResult
        ``margin`` is the minimum of ``Re G(jω)`` (units of ``G``) and
        ``critical_frequency`` where it occurs (rad/s; ``inf`` for the
        high-frequency limit).

    Notes
    -----
    Tolerance: a frequency passes when ``Re G >= -(PR_RTOL |G| + floor)``
    with ``PR_RTOL = 1e-9`` and ``floor = 1e-12 median|G|`` over the grid.
    Poles within ``1e-9`` (relative) of the axis count as on the axis; a
    residue counts as real when ``|Im r| <= 1e-6 |r|``.  Pole-zero pairs
    that coincide to ``1e-9`` relative are cancelled first.
    """
    if sys.dt not in (0, None):
        raise ValueError("positive_real needs a continuous-time system; use discrete_positive_real")
    num, den = _num_den(sys)
    num, den = _cancel_origin(num, den)
    if num.size == 1 and num[0] == 0.0:
        return PassivityResult(True, _PR_METHOD, 0.0, 0.0, None, "G is identically zero.")

    z_all, p_all = _roots(num), _roots(den)
    scale = _root_scale(z_all, p_all)
    zeros, poles = _cancel_roots(z_all, p_all, 1e-3 * scale)
    gain = num[0] / den[0]
    rel_deg = (den.size - 1) - (num.size - 1)  # > 0: strictly proper
    problems: list[str] = []

    def on_axis_tol(p):
        return _ROOT_RTOL * max(abs(p), 1e-3 * scale)

    rhp = [p for p in poles if p.real > on_axis_tol(p)]
    if rhp:
        p = max(rhp, key=lambda q: q.real)
        problems.append(f"pole in the open right half plane at s = {p:.6g}")
    axis = np.array([p for p in poles if abs(p.real) <= on_axis_tol(p)], dtype=complex)
    axis_freqs = []
    for p in axis:
        close = np.abs(axis - p) <= _MULT_RTOL * max(abs(p), 1e-3 * scale)
        if np.count_nonzero(close) > 1:
            problems.append(f"repeated imaginary-axis pole at s = {p:.6g}")
            continue
        r = _residue(p, gain, zeros, poles)
        if not (r.real > 0 and abs(r.imag) <= _RESIDUE_RTOL * abs(r)):
            problems.append(f"imaginary-axis pole at s = {p:.6g} has residue {r:.6g}")
        axis_freqs.append(abs(p.imag))
    if rel_deg < -1:
        problems.append(f"numerator degree exceeds denominator degree by {-rel_deg} (> 1)")
    elif rel_deg == -1 and not gain > 0:
        problems.append(f"pole at infinity has residue lim G(s)/s = {gain:.6g} <= 0")
    elif rel_deg >= 2:
        problems.append(f"relative degree {rel_deg} >= 2 (a PR function has -1, 0 or 1)")

    # Frequency grid.
    if omega is None:
        mags = np.abs(np.concatenate([z_all, p_all]))
        mags = mags[mags > 0]
        lo, hi = (mags.min(), mags.max()) if mags.size else (1.0, 1.0)
        dec_lo, dec_hi = math.log10(lo) - 3.0, math.log10(hi) + 3.0
        npts = max(4096, int(400 * (dec_hi - dec_lo)))
        parts = [np.logspace(dec_lo, dec_hi, npts)]
        for r in np.concatenate([z_all, p_all]):
            w0 = abs(r.imag)
            if w0 > 0 and abs(r.real) < 0.5 * w0:
                width = max(abs(r.real), 1e-9 * w0)
                parts.append(w0 + width * np.linspace(-50.0, 50.0, 201))
        w = np.concatenate(parts)
    else:
        w = np.abs(np.asarray(omega, dtype=float).ravel())
    w = w[np.isfinite(w) & (w > 0)]
    for w0 in axis_freqs:
        if w0 > 0:
            w = w[np.abs(w - w0) > 1e-7 * w0]
    w = np.unique(w)

    def G(wv):
        s = 1j * np.asarray(wv, dtype=float)
        with np.errstate(all="ignore"):
            return np.polyval(num, s) / np.polyval(den, s)

    def re_g(u):  # u = log10(ω)
        return np.real(G(10.0 ** np.asarray(u)))

    vals = G(w)
    keep = np.isfinite(vals)
    w, vals = w[keep], vals[keep]

    extra: list[tuple[float, complex]] = []
    # ω = 0 limit (finite unless a repeated pole at the origin).
    if den[-1] != 0.0:
        extra.append((0.0, complex(num[-1] / den[-1])))
    elif den.size > 1 and den[-2] != 0.0:
        # G = g(s)/s with g = num/d1, d = s d1: Re G(jω) -> g'(0).
        d1 = den[:-1]
        n0, n1 = num[-1], (num[-2] if num.size > 1 else 0.0)
        e0, e1 = d1[-1], (d1[-2] if d1.size > 1 else 0.0)
        extra.append((0.0, complex((n1 * e0 - n0 * e1) / e0**2)))
    # ω -> inf limit: Re of the polynomial part q1 s + q0 is q0.
    if rel_deg >= -1:
        q, _ = np.polydiv(num, den)
        extra.append((math.inf, complex(q[-1] if rel_deg <= 0 else 0.0)))

    if w.size:
        u = np.log10(w)
        u_star, _ = _refine(re_g, u, np.real(vals), largest=False)
        extra.append((float(10.0**u_star), complex(G(np.array([10.0**u_star]))[0])))
    return _finish_pr(_PR_METHOD, problems, w, vals, extra)


def discrete_positive_real(sys, omega=None) -> PassivityResult:
    """Positive-real test of a discrete-time SISO port function.

    ``G(z)`` is discrete positive real iff (Hitz & Anderson 1969, "Discrete
    positive-real functions and their application to system stability",
    Proc. IEE 116(1), obtained from the continuous test through
    ``z = (1 + s)/(1 - s)``):

    1. ``G`` is analytic in ``|z| > 1`` (so it must be proper: no pole at
       infinity);
    2. poles on the unit circle are simple, and at such a pole ``p`` the
       residue ``r`` satisfies ``r / p`` real positive (``r > 0`` at
       ``z = 1``, ``r < 0`` at ``z = -1``);
    3. ``Re G(e^{jωT}) >= 0`` for ``0 <= ω <= π/T``.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Discrete-time SISO system; ``sys.dt`` is the sample time ``T`` (s).
        With ``dt=True`` ``T = 1`` and frequencies are in rad/sample.
    omega : array_like, optional
        Frequencies in rad/s within ``[0, π/T]`` to evaluate instead of the
        uniform grid (4096 points plus clusters near lightly damped poles
        and zeros).  The minimum is refined in both cases.

    Returns
    -------
    PassivityResult
        ``margin`` is the minimum of ``Re G(e^{jωT})`` (units of ``G``),
        ``critical_frequency`` where it occurs (rad/s).

    Notes
    -----
    Same tolerances as :func:`positive_real`: ``Re G >= -(1e-9 |G| +
    1e-12 median|G|)``; poles within ``1e-9`` of the unit circle count as
    on it.  A simple pole on the unit circle contributes a finite real part
    there (``Re{r/(e^{jθ} - 1)} = -r/2`` near ``z = 1``), so grid points
    within ``1e-7`` rad of such poles are dropped and their neighbours
    carry the test.
    """
    T, _ = _discrete_T(sys, None)
    num, den = _num_den(sys)
    num, den = _cancel_origin(num, den)
    if num.size == 1 and num[0] == 0.0:
        return PassivityResult(True, _DPR_METHOD, 0.0, 0.0, None, "G is identically zero.")
    problems: list[str] = []
    if num.size > den.size:
        problems.append("G is improper (pole at z = infinity, outside the unit disc)")

    z_all, p_all = _roots(num), _roots(den)
    zeros, poles = _cancel_roots(z_all, p_all, 1.0)
    gain = num[0] / den[0]
    outside = [p for p in poles if abs(p) > 1.0 + _ROOT_RTOL]
    if outside:
        p = max(outside, key=abs)
        problems.append(f"pole outside the unit circle at z = {p:.6g}")
    circle = np.array([p for p in poles if abs(abs(p) - 1.0) <= _ROOT_RTOL], dtype=complex)
    circle_angles = []
    for p in circle:
        if np.count_nonzero(np.abs(circle - p) <= _MULT_RTOL) > 1:
            problems.append(f"repeated unit-circle pole at z = {p:.6g}")
            continue
        r = _residue(p, gain, zeros, poles) / p
        if not (r.real > 0 and abs(r.imag) <= _RESIDUE_RTOL * abs(r)):
            problems.append(f"unit-circle pole at z = {p:.6g} has residue/pole {r:.6g}")
        circle_angles.append(abs(float(np.angle(p))))

    if omega is None:
        parts = [np.linspace(0.0, math.pi, 4096)]
        for r in np.concatenate([z_all, p_all]):
            if abs(r) > 0.5:
                width = max(abs(abs(r) - 1.0), 1e-9)
                parts.append(abs(float(np.angle(r))) + width * np.linspace(-50.0, 50.0, 201))
        theta = np.concatenate(parts)
    else:
        theta = np.asarray(omega, dtype=float).ravel() * T
        if np.any(theta < -1e-12) or np.any(theta > math.pi * (1 + 1e-12)):
            raise ValueError("omega must lie within [0, π/T]")
    theta = np.unique(np.clip(theta[np.isfinite(theta)], 0.0, math.pi))
    for a in circle_angles:
        theta = theta[np.abs(theta - a) > 1e-7]

    def G(th):
        z = np.exp(1j * np.asarray(th, dtype=float))
        with np.errstate(all="ignore"):
            return np.polyval(num, z) / np.polyval(den, z)

    vals = G(theta)
    keep = np.isfinite(vals)
    theta, vals = theta[keep], vals[keep]
    extra: list[tuple[float, complex]] = []
    if theta.size:
        t_star, _ = _refine(lambda t: np.real(G(t)), theta, np.real(vals), largest=False)
        extra.append((t_star / T, complex(G(np.array([t_star]))[0])))
    return _finish_pr(_DPR_METHOD, problems, theta / T, vals, extra)


def lmi_passive(sys) -> bool:
    """Passivity by the KYP lemma as an LMI, via :func:`control.ispassive`.

    Thin wrapper for cross-checking the frequency tests (McCourt &
    Antsaklis 2013, ISIS-2013-008; needs ``cvxopt``).  Continuous or
    discrete time, proper systems only.  A static gain (no states), which
    ``control.ispassive`` cannot handle, is passive iff ``D >= 0``.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Proper SISO system.

    Returns
    -------
    bool
        ``True`` when the LMI is feasible.  Near the passivity boundary the
        SDP solver's verdict is not reliable.
    """
    num, den = _num_den(sys)
    if num.size > den.size:
        raise ValueError("lmi_passive needs a proper system; use positive_real for improper ones")
    ss = control.ss(sys) if not isinstance(sys, control.StateSpace) else sys
    if ss.nstates == 0:
        return bool(float(np.asarray(ss.D)[0, 0]) >= 0.0)
    return bool(control.ispassive(ss))
