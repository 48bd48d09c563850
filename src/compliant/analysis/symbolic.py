"""Symbolic closed-loop characteristic polynomials and stability conditions.

Every polynomial here is *derived* with sympy from the time-domain equations of
the loop (robot, control law, environment), never typed in. The conventions
are those of ``shared/design/physics.md``:

* ``x`` is the contact point, positive **into** the environment;
* ``f_ext`` is the force the environment exerts **on the robot** (positive
  along ``+x``); in contact ``f_ext = -(K_e (x - x_e) + D_e v)``;
* robot: ``M_r a + D_r v + K_r x = u + f_ext``;
* target: ``M_d e'' + D_d e' + K_d e = f_ext`` with ``e = x - x_d``.

All loops are linear and in permanent contact. The references ``x_d(t)`` and
the surface position ``x_e`` enter only as forcing terms, so the characteristic
polynomial does not depend on them (``x_d`` constant is the case of interest).

Derivation method (Laplace domain, zero initial conditions, inputs set to
zero): each unknown signal ``q(t)`` becomes ``Q(s)``, each derivative
``q^(k)(t)`` becomes ``s^k Q(s)``. The equations then read ``P(s) Q(s) = 0``
and the characteristic polynomial is ``det P(s)``, normalised as described in
:func:`normalise_polynomial`.

Stability conditions are given in two equivalent forms:

* ``routh_column``: the first column of the Routh array (rational in the
  parameters);
* ``routh_conditions``: the same conditions with denominators cleared. The
  product of the first ``k`` Routh entries below ``a_n`` is the ``k``-th
  leading principal minor ``Delta_k`` of the Hurwitz matrix, so with
  ``a_n > 0`` the conjunction "every Routh entry > 0" is the conjunction
  ``a_n > 0, Delta_1 > 0, ..., Delta_{n-1} > 0, a_0 > 0`` (the last because
  ``Delta_n = a_0 Delta_{n-1}``). These are polynomials in the parameters.

The module also derives the lesson's Problem 1 with the physical sign
(:func:`problem1_closed_forms`) and the explicit (forward) Euler stability
limit of the virtual mass-spring-damper (:func:`euler_jury_conditions`,
:func:`euler_stability_bound`, :func:`euler_stability_limit`).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy

from compliant.analysis.euler import euler_stability_limit

__all__ = [
    "PARAMETER_NAMES",
    "SymbolicLoop",
    "Problem1Result",
    "derive_all",
    "derive_loop",
    "routh_array",
    "routh_first_column",
    "hurwitz_conditions",
    "hurwitz_matrix",
    "condition_can_fail",
    "operator_matrix",
    "normalise_polynomial",
    "render_text",
    "substitute",
    "evaluate_conditions",
    "is_hurwitz_numeric",
    "problem1_closed_forms",
    "euler_jury_conditions",
    "euler_stability_bound",
    "euler_stability_limit",
    "forward_euler_matrix",
    "s",
    "t",
]

# ---------------------------------------------------------------------------
# Symbols
# ---------------------------------------------------------------------------

#: Laplace variable.
s = sympy.Symbol("s")
#: Time.
t = sympy.Symbol("t", real=True)

_POSITIVE = ("M_r", "M_d", "D_d", "Kp", "omega_tau")
_NONNEGATIVE = ("D_r", "K_r", "K_d", "K_e", "D_e", "Kv")

#: Names of the parameter symbols, as accepted by :func:`substitute`.
PARAMETER_NAMES: tuple[str, ...] = (
    "M_r",
    "D_r",
    "K_r",
    "M_d",
    "D_d",
    "K_d",
    "K_e",
    "D_e",
    "Kp",
    "Kv",
    "omega_tau",
)

_SYM: dict[str, sympy.Symbol] = {
    **{n: sympy.Symbol(n, positive=True) for n in _POSITIVE},
    **{n: sympy.Symbol(n, nonnegative=True) for n in _NONNEGATIVE},
}

M_r, D_r, K_r = _SYM["M_r"], _SYM["D_r"], _SYM["K_r"]
M_d, D_d, K_d = _SYM["M_d"], _SYM["D_d"], _SYM["K_d"]
K_e, D_e = _SYM["K_e"], _SYM["D_e"]
Kp, Kv, omega_tau = _SYM["Kp"], _SYM["Kv"], _SYM["omega_tau"]

#: Surface rest position (constant).
x_e = sympy.Symbol("x_e", real=True)

# Signals (functions of time).
_x = sympy.Function("x", real=True)(t)  # robot contact point
_x_d = sympy.Function("x_d", real=True)(t)  # reference (input)
_x_c = sympy.Function("x_c", real=True)(t)  # admittance virtual position
_u = sympy.Function("u", real=True)(t)  # actuator force
_u_cmd = sympy.Function("u_cmd", real=True)(t)  # commanded actuator force
_f = sympy.Function("f_ext", real=True)(t)  # environment force on the robot

_INPUTS = (_x_d, x_e)


def _d(q: sympy.Expr, k: int = 1) -> sympy.Expr:
    """Time derivative ``d^k q / dt^k`` (unevaluated-friendly helper)."""
    return sympy.Derivative(q, (t, k))


# ---------------------------------------------------------------------------
# Data containers
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SymbolicLoop:
    """A derived closed loop.

    Attributes
    ----------
    name : str
        Key of the loop in :func:`derive_all`.
    description : str
        One-line human description.
    equations : tuple of sympy.Eq
        The time-domain equations the polynomial was derived from. Signals are
        functions of ``t``: ``x`` (contact point), ``x_d`` (reference),
        ``x_c`` (virtual position), ``u`` (actuator force), ``u_cmd``,
        ``f_ext`` (force of the environment on the robot).
    unknowns : tuple of sympy.Expr
        The signals solved for (the others are inputs).
    polynomial : sympy.Poly
        Characteristic polynomial in ``s``, *not* monic: denominators cleared,
        common parameter factors removed, positive leading coefficient (see
        :func:`normalise_polynomial`).
    routh_column : tuple of sympy.Expr
        First column of the Routh array (``a_n`` first), each entry cancelled.
    routh_conditions : tuple of sympy.Expr
        Expressions that must all be ``> 0`` for Hurwitz stability; the Routh
        first column with denominators cleared (``a_n, Delta_1, ...,
        Delta_{n-1}, a_0``), factored.
    open_conditions : tuple of sympy.Expr
        The subset of ``routh_conditions`` that can fail for admissible
        parameters (``M_r, M_d, D_d, Kp, omega_tau > 0``; ``D_r, K_r, K_d,
        K_e, D_e, Kv >= 0``): those with a negative coefficient, see
        :func:`condition_can_fail`. Empty means stable for every admissible
        parameter set (degenerate cases such as zero total stiffness, a
        marginal pole at ``s = 0``, aside).
    """

    name: str
    description: str
    equations: tuple[sympy.Eq, ...]
    unknowns: tuple[sympy.Expr, ...]
    polynomial: sympy.Poly
    routh_column: tuple[sympy.Expr, ...]
    routh_conditions: tuple[sympy.Expr, ...]
    open_conditions: tuple[sympy.Expr, ...]

    @property
    def expr(self) -> sympy.Expr:
        """The polynomial as an expression, collected in ``s``."""
        return sympy.collect(self.polynomial.as_expr(), s)

    @property
    def order(self) -> int:
        """Degree of the characteristic polynomial."""
        return int(self.polynomial.degree())

    @property
    def parameters(self) -> tuple[str, ...]:
        """Names of the parameters the polynomial depends on, sorted."""
        return tuple(sorted(sym.name for sym in self.polynomial.free_symbols - {s}))


@dataclass(frozen=True)
class Problem1Result:
    """Lesson Problem 1 (rendered stiffness in contact) with the physical sign.

    Attributes
    ----------
    equations : tuple of sympy.Eq
        Robot, PD law and spring environment.
    x_ss : sympy.Expr
        General steady-state position ``(K_d x_d + K_e x_e) / (K_r + K_d + K_e)``.
    x_ss_lesson : sympy.Expr
        Steady state for ``x_e = 0, K_r = 0``: ``K_d x_d / (K_d + K_e)``.
    f_ss : sympy.Expr
        Steady-state force of the environment on the robot (``x_e = 0, K_r = 0``),
        negative when pushing into the surface.
    K_eff : sympy.Expr
        Effective stiffness ``-f_ss / x_d = K_d K_e / (K_d + K_e)`` (springs in
        series).
    K_eff_rigid_limit : sympy.Expr
        ``lim_{K_e -> oo} K_eff`` (equals ``K_d``).
    K_eff_soft_limit : sympy.Expr
        ``lim_{K_e -> 0} K_eff`` (equals ``0``).
    """

    equations: tuple[sympy.Eq, ...]
    x_ss: sympy.Expr
    x_ss_lesson: sympy.Expr
    f_ss: sympy.Expr
    K_eff: sympy.Expr
    K_eff_rigid_limit: sympy.Expr
    K_eff_soft_limit: sympy.Expr


# ---------------------------------------------------------------------------
# Generic machinery
# ---------------------------------------------------------------------------


def _to_laplace(
    expr: sympy.Expr, unknowns: Sequence[sympy.Expr], images: Sequence[sympy.Symbol]
) -> sympy.Expr:
    """Laplace image of a linear differential expression, inputs set to zero."""
    rule: dict[sympy.Expr, sympy.Expr] = {}
    for der in expr.atoms(sympy.Derivative):
        order = sum(int(c) for _, c in der.variable_count)
        if der.expr in unknowns:
            rule[der] = s**order * images[list(unknowns).index(der.expr)]
        else:
            rule[der] = sympy.S.Zero
    rule.update(dict(zip(unknowns, images, strict=True)))
    rule.update({inp: sympy.S.Zero for inp in _INPUTS})
    return sympy.expand(expr.xreplace(rule))


def operator_matrix(equations: Sequence[sympy.Eq], unknowns: Sequence[sympy.Expr]) -> sympy.Matrix:
    """Polynomial operator matrix ``P(s)`` of a linear ODE system.

    Parameters
    ----------
    equations : sequence of sympy.Eq
        Linear time-domain equations, as many as unknowns.
    unknowns : sequence of sympy.Expr
        The unknown signals (functions of ``t``).

    Returns
    -------
    sympy.Matrix
        ``P(s)`` such that the homogeneous Laplace-domain system is
        ``P(s) Q(s) = 0``.

    Raises
    ------
    ValueError
        If the system is not square or not linear in the unknowns.
    """
    if len(equations) != len(unknowns):
        raise ValueError("need as many equations as unknowns")
    images = [sympy.Dummy(f"L_{i}") for i in range(len(unknowns))]
    exprs = [_to_laplace(eq.lhs - eq.rhs, unknowns, images) for eq in equations]
    mat, rhs = sympy.linear_eq_to_matrix(exprs, images)
    if any(sympy.simplify(r) != 0 for r in rhs):
        raise ValueError("equations are not homogeneous-linear after removing inputs")
    return mat


def normalise_polynomial(expr: sympy.Expr) -> sympy.Poly:
    """Normalise a characteristic polynomial in ``s``.

    Denominators are cleared, the content (the gcd of the coefficients as
    polynomials in the parameters, which does not depend on ``s`` and so does
    not move roots) is removed, and the sign is chosen so that the leading
    coefficient is positive when every parameter equals 1.

    Parameters
    ----------
    expr : sympy.Expr
        Expression polynomial in ``s`` (rational in the parameters).

    Returns
    -------
    sympy.Poly
        The normalised polynomial in ``s`` (not monic).
    """
    num, _den = sympy.fraction(sympy.together(sympy.expand(expr)))
    poly = sympy.Poly(sympy.expand(num), s)
    _content, prim = poly.primitive()
    ones = {sym: 1 for sym in prim.free_symbols - {s}}
    lc = sympy.sympify(prim.LC()).subs(ones)
    if lc == 0:
        raise ValueError("leading coefficient vanishes at unit parameters")
    if lc < 0:
        prim = -prim
    return prim


def _as_poly(poly: sympy.Poly | sympy.Expr | Sequence) -> sympy.Poly:
    if isinstance(poly, sympy.Poly):
        return poly if poly.gens == (s,) else sympy.Poly(poly.as_expr(), s)
    if isinstance(poly, sympy.Expr):
        return sympy.Poly(poly, s)
    return sympy.Poly(list(poly), s)


def routh_array(poly: sympy.Poly | sympy.Expr | Sequence) -> sympy.Matrix:
    """Routh array of a polynomial in ``s``.

    Parameters
    ----------
    poly : sympy.Poly, sympy.Expr or sequence
        Polynomial in :data:`s`, or its coefficients, highest power first.

    Returns
    -------
    sympy.Matrix
        ``(n + 1) x ceil((n + 1) / 2)`` array; row ``k`` is the ``s^(n-k)``
        row. Entries are cancelled rational expressions. A first-column entry
        that is identically zero (a degenerate case, never Hurwitz) is
        replaced by the positive symbol ``epsilon`` of the textbook
        epsilon-method so the array can be completed; take ``epsilon -> 0+``
        to read sign changes. A whole zero row (roots symmetric about the
        origin) is not replaced by the auxiliary-polynomial derivative; use
        :func:`hurwitz_conditions` as the stability test, which needs no
        division.
    """
    p = _as_poly(poly)
    c = [sympy.sympify(ci) for ci in p.all_coeffs()]
    n = len(c) - 1
    width = (n + 2) // 2
    row0 = c[0::2] + [sympy.S.Zero] * (width - len(c[0::2]))
    row1 = c[1::2] + [sympy.S.Zero] * (width - len(c[1::2]))
    rows = [row0, row1][: n + 1]
    eps = sympy.Symbol("epsilon", positive=True)
    for _ in range(2, n + 1):
        prev, cur = rows[-2], rows[-1]
        piv = cur[0]
        if sympy.cancel(piv) == 0:
            piv = eps
            cur = [eps, *cur[1:]]
            rows[-1] = cur
        new = [
            sympy.cancel((piv * prev[j + 1] - prev[0] * cur[j + 1]) / piv) for j in range(width - 1)
        ]
        rows.append(new + [sympy.S.Zero])
    return sympy.Matrix(rows)


def routh_first_column(poly: sympy.Poly | sympy.Expr | Sequence) -> tuple[sympy.Expr, ...]:
    """First column of the Routh array, ``a_n`` first, each entry cancelled.

    Parameters
    ----------
    poly : sympy.Poly, sympy.Expr or sequence
        Polynomial in :data:`s`, or its coefficients, highest power first.

    Returns
    -------
    tuple of sympy.Expr
        ``n + 1`` entries.
    """
    arr = routh_array(poly)
    return tuple(sympy.cancel(arr[k, 0]) for k in range(arr.rows))


def hurwitz_matrix(poly: sympy.Poly | sympy.Expr | Sequence) -> sympy.Matrix:
    """Hurwitz matrix ``H[i, j] = a_{n - (2 j - i)}`` (1-based i, j).

    Parameters
    ----------
    poly : sympy.Poly, sympy.Expr or sequence
        Polynomial in :data:`s`, or its coefficients, highest power first.

    Returns
    -------
    sympy.Matrix
        ``n x n`` Hurwitz matrix.
    """
    c = [sympy.sympify(ci) for ci in _as_poly(poly).all_coeffs()]
    n = len(c) - 1
    h = sympy.zeros(n, n)
    for i in range(n):
        for j in range(n):
            idx = 2 * (j + 1) - (i + 1)
            if 0 <= idx <= n:
                h[i, j] = c[idx]
    return h


def hurwitz_conditions(poly: sympy.Poly | sympy.Expr | Sequence) -> tuple[sympy.Expr, ...]:
    """Routh-Hurwitz conditions, all of which must be ``> 0``.

    The Routh first column with denominators cleared: ``a_n``, the Hurwitz
    minors ``Delta_1 ... Delta_{n-1}``, and ``a_0``. Since the product of the
    first ``k`` Routh entries below ``a_n`` equals ``Delta_k`` and
    ``Delta_n = a_0 Delta_{n-1}``, "all these > 0" is equivalent to "every
    Routh first-column entry > 0", i.e. to every root having a negative real
    part. There is no division, so degenerate (zero-pivot) cases are handled:
    some condition is then ``<= 0``.

    Parameters
    ----------
    poly : sympy.Poly, sympy.Expr or sequence
        Polynomial in :data:`s`, or its coefficients, highest power first.

    Returns
    -------
    tuple of sympy.Expr
        ``n + 1`` factored expressions (numbers for a numeric polynomial).
    """
    p = _as_poly(poly)
    c = [sympy.sympify(ci) for ci in p.all_coeffs()]
    n = len(c) - 1
    if n == 0:
        return (sympy.factor(c[0]),)
    h = hurwitz_matrix(p)
    minors = [h[:k, :k].det(method="berkowitz") for k in range(1, n)]
    conds = [c[0], *minors, c[-1]]
    return tuple(sympy.factor(sympy.expand(ci)) for ci in conds)


def condition_can_fail(cond: sympy.Expr) -> bool:
    """Whether a condition ``cond > 0`` can fail for admissible, non-degenerate parameters.

    Parameters
    ----------
    cond : sympy.Expr
        A Routh-Hurwitz condition (a polynomial in the parameters).

    Returns
    -------
    bool
        ``False`` when ``cond`` is positive by the sign assumptions alone, or
        is a polynomial whose coefficients are all positive (a sum of
        nonnegative terms: it vanishes only in degenerate cases such as
        ``K_d = K_e = K_r = 0``, a free pole at ``s = 0``); ``True``
        otherwise (some coefficient is negative).
    """
    cond = sympy.sympify(cond)
    if cond.is_positive is True:
        return False
    params = sorted(cond.free_symbols, key=str)
    if not params:
        return not bool(cond > 0)
    num, den = sympy.fraction(sympy.together(cond))
    if den.is_positive is not True:
        return True
    coeffs = sympy.Poly(sympy.expand(num), *params).coeffs()
    return not all(c > 0 for c in coeffs)


def _open(conds: Iterable[sympy.Expr]) -> tuple[sympy.Expr, ...]:
    return tuple(ci for ci in conds if condition_can_fail(ci))


def _make_loop(
    name: str,
    description: str,
    equations: Sequence[sympy.Eq],
    unknowns: Sequence[sympy.Expr],
) -> SymbolicLoop:
    mat = operator_matrix(equations, unknowns)
    poly = normalise_polynomial(mat.det(method="berkowitz"))
    conds = hurwitz_conditions(poly)
    return SymbolicLoop(
        name=name,
        description=description,
        equations=tuple(equations),
        unknowns=tuple(unknowns),
        polynomial=poly,
        routh_column=routh_first_column(poly),
        routh_conditions=conds,
        open_conditions=_open(conds),
    )


# ---------------------------------------------------------------------------
# The loops
# ---------------------------------------------------------------------------


def _robot_eq() -> sympy.Eq:
    return sympy.Eq(M_r * _d(_x, 2) + D_r * _d(_x) + K_r * _x, _u + _f)


def _env_eq() -> sympy.Eq:
    return sympy.Eq(_f, -(K_e * (_x - x_e) + D_e * _d(_x)))


def _pd_law() -> sympy.Expr:
    return K_d * (_x_d - _x) + D_d * (_d(_x_d) - _d(_x))


def _virtual_eq(position: sympy.Expr) -> sympy.Eq:
    return sympy.Eq(
        M_d * _d(position, 2) + D_d * _d(position) + K_d * (position - _x_d),
        _f,
    )


def _impedance_pd() -> SymbolicLoop:
    eqs = (_robot_eq(), sympy.Eq(_u, _pd_law()), _env_eq())
    return _make_loop(
        "impedance_pd",
        "impedance, PD law u = K_d (x_d - x) + D_d (v_d - v), ideal torque loop",
        eqs,
        (_x, _u, _f),
    )


def _impedance_torque_loop() -> SymbolicLoop:
    eqs = (
        _robot_eq(),
        sympy.Eq(_d(_u), omega_tau * (_u_cmd - _u)),
        sympy.Eq(_u_cmd, _pd_law()),
        _env_eq(),
    )
    return _make_loop(
        "impedance_torque_loop",
        "impedance, PD law through a first-order torque loop u' = omega_tau (u_cmd - u)",
        eqs,
        (_x, _u, _u_cmd, _f),
    )


def _impedance_inertia_shaping() -> SymbolicLoop:
    law = (
        (M_r / M_d) * _pd_law() + M_r * _d(_x_d, 2) + (M_r / M_d - 1) * _f + D_r * _d(_x) + K_r * _x
    )
    eqs = (_robot_eq(), sympy.Eq(_u, law), _env_eq())
    return _make_loop(
        "impedance_inertia_shaping",
        "impedance with inertia shaping (force feedback), ideal torque loop",
        eqs,
        (_x, _u, _f),
    )


def _admittance_ideal_servo() -> SymbolicLoop:
    eqs = (_virtual_eq(_x_c), sympy.Eq(_x, _x_c), _env_eq())
    return _make_loop(
        "admittance_ideal_servo",
        "admittance, ideal position servo x = x_c (lesson Problem 2, physical sign)",
        eqs,
        (_x, _x_c, _f),
    )


def _admittance_servo(kv: sympy.Expr, name: str, description: str) -> SymbolicLoop:
    servo = Kp * (_x_c - _x) + kv * (_d(_x_c) - _d(_x))
    eqs = (_robot_eq(), sympy.Eq(_u, servo), _virtual_eq(_x_c), _env_eq())
    return _make_loop(name, description, eqs, (_x, _u, _x_c, _f))


@functools.lru_cache(maxsize=1)
def _derive_all_cached() -> tuple[tuple[str, SymbolicLoop], ...]:
    loops = (
        _impedance_pd(),
        _impedance_torque_loop(),
        _impedance_inertia_shaping(),
        _admittance_ideal_servo(),
        _admittance_servo(
            Kv,
            "admittance_pd_servo",
            "admittance, continuous PD servo u = Kp (x_c - x) + Kv (v_c - v), ideal force sensing",
        ),
        _admittance_servo(
            sympy.S.Zero,
            "admittance_p_servo",
            "admittance, continuous P-only servo u = Kp (x_c - x) (the lesson's servo)",
        ),
    )
    return tuple((lp.name, lp) for lp in loops)


def derive_all() -> dict[str, SymbolicLoop]:
    """Derive every closed loop.

    Returns
    -------
    dict of str to SymbolicLoop
        Keys, in order: ``impedance_pd``, ``impedance_torque_loop``,
        ``impedance_inertia_shaping``, ``admittance_ideal_servo``,
        ``admittance_pd_servo``, ``admittance_p_servo``. The derivation is
        cached; a new dict is returned each call.
    """
    return dict(_derive_all_cached())


def derive_loop(name: str) -> SymbolicLoop:
    """Derive one loop by name (see :func:`derive_all`).

    Parameters
    ----------
    name : str
        Loop key.

    Returns
    -------
    SymbolicLoop

    Raises
    ------
    KeyError
        Unknown name.
    """
    loops = derive_all()
    if name not in loops:
        raise KeyError(f"unknown loop {name!r}; known: {', '.join(loops)}")
    return loops[name]


# ---------------------------------------------------------------------------
# Numeric evaluation
# ---------------------------------------------------------------------------


@functools.lru_cache(maxsize=64)
def _lambdified(exprs: tuple[sympy.Expr, ...]) -> tuple[tuple[str, ...], object]:
    syms = sorted(set().union(*(sympy.sympify(e).free_symbols for e in exprs)), key=str)
    names = tuple(sym.name for sym in syms)
    fn = sympy.lambdify(syms, list(exprs), modules="math")
    return names, fn


def _evaluate(exprs: tuple[sympy.Expr, ...], values: Mapping[str, float]) -> np.ndarray:
    names, fn = _lambdified(exprs)
    missing = [n for n in names if n not in values]
    if missing:
        raise ValueError(f"missing parameter values: {', '.join(missing)}")
    return np.array(fn(*(float(values[n]) for n in names)), dtype=float)  # type: ignore[operator]


def substitute(loop: SymbolicLoop, values: Mapping[str, float]) -> np.ndarray:
    """Numeric roots of a loop's characteristic polynomial.

    Parameters
    ----------
    loop : SymbolicLoop
        A derived loop.
    values : mapping of str to float
        Parameter values by name (``M_r, D_r, K_r, M_d, D_d, K_d, K_e, D_e,
        Kp, Kv, omega_tau``). Every parameter of the loop must be present;
        extra names are ignored, so one dict can serve every loop.

    Returns
    -------
    numpy.ndarray
        Complex roots (continuous-time poles), sorted by real part then
        imaginary part.

    Raises
    ------
    ValueError
        A parameter of the loop is missing.
    """
    coeffs = _evaluate(tuple(loop.polynomial.all_coeffs()), values)
    roots = np.roots(coeffs).astype(complex)
    return roots[np.lexsort((roots.imag, roots.real))]


def evaluate_conditions(loop: SymbolicLoop, values: Mapping[str, float]) -> np.ndarray:
    """Numeric values of ``loop.routh_conditions``.

    Parameters
    ----------
    loop : SymbolicLoop
        A derived loop.
    values : mapping of str to float
        Parameter values by name (see :func:`substitute`).

    Returns
    -------
    numpy.ndarray
        One value per condition; the loop is Hurwitz-stable iff all are > 0.
    """
    return _evaluate(tuple(loop.routh_conditions), values)


def is_hurwitz_numeric(loop: SymbolicLoop, values: Mapping[str, float]) -> bool:
    """Whether all Routh-Hurwitz conditions hold for the given values.

    Parameters
    ----------
    loop : SymbolicLoop
        A derived loop.
    values : mapping of str to float
        Parameter values by name (see :func:`substitute`).

    Returns
    -------
    bool
    """
    return bool(np.all(evaluate_conditions(loop, values) > 0.0))


# ---------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------


def render_text(
    loops: Mapping[str, SymbolicLoop] | Iterable[SymbolicLoop] | None = None, pretty: bool = False
) -> str:
    """Plain-text rendering for a CLI ``--symbolic`` print.

    Parameters
    ----------
    loops : mapping or iterable of SymbolicLoop, optional
        Loops to render; default every loop of :func:`derive_all`.
    pretty : bool, default False
        Use ``sympy.pretty`` (ASCII 2-D layout) instead of one-line ``str``.

    Returns
    -------
    str
        For each loop: its description, equations, characteristic polynomial
        and the Routh-Hurwitz conditions (each ``> 0``), with those not implied
        by the parameter signs marked ``[open]``.
    """
    if loops is None:
        loops = derive_all()
    items = list(loops.values()) if isinstance(loops, Mapping) else list(loops)

    def fmt(e: sympy.Basic) -> str:
        return sympy.pretty(e, use_unicode=False) if pretty else sympy.sstr(e)

    lines = [
        "Closed-loop characteristic polynomials (continuous time, in contact, x_d constant).",
        "Sign convention: f_ext is the force of the environment on the robot, +x into the surface;",
        "parameters M_r, M_d, D_d, Kp, omega_tau > 0 and D_r, K_r, K_d, K_e, D_e, Kv >= 0.",
        "",
    ]
    for lp in items:
        lines.append(f"[{lp.name}] {lp.description}")
        lines.append("  equations:")
        for eq in lp.equations:
            lines.append("    " + sympy.sstr(eq).replace("(t)", ""))
        lines.append(f"  p(s) (order {lp.order}) =")
        for ln in fmt(lp.expr).splitlines():
            lines.append("    " + ln)
        lines.append("  Routh-Hurwitz conditions (each > 0):")
        for ci in lp.routh_conditions:
            tag = "  [open]" if ci in lp.open_conditions else ""
            text = fmt(ci).splitlines()
            lines.append("    " + text[0] + (tag if len(text) == 1 else ""))
            for ln in text[1:]:
                lines.append("    " + ln)
            if len(text) > 1 and tag:
                lines.append("    " + tag.strip())
        if not lp.open_conditions:
            lines.append("  -> stable for every admissible parameter set.")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


# ---------------------------------------------------------------------------
# Lesson Problem 1 with the physical sign
# ---------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def problem1_closed_forms() -> Problem1Result:
    """Steady state and series stiffness of the PD impedance loop in contact.

    Derived from ``M_r x'' + D_r x' + K_r x = u + f_ext``,
    ``u = K_d (x_d - x) - D_d x'`` and ``f_ext = -K_e (x - x_e)`` by setting
    the derivatives to zero (``x_d`` constant).

    Returns
    -------
    Problem1Result
        ``x_ss = K_d x_d / (K_d + K_e)`` (for ``x_e = 0, K_r = 0``) and
        ``K_eff = K_d K_e / (K_d + K_e) -> K_d`` as ``K_e -> oo``.
    """
    xd = sympy.Symbol("x_d", real=True)
    eqs = (
        _robot_eq(),
        sympy.Eq(_u, K_d * (xd - _x) - D_d * _d(_x)),
        sympy.Eq(_f, -K_e * (_x - x_e)),
    )
    # Steady state: derivatives vanish, x = x_ss.
    rule = {_d(_x, 2): 0, _d(_x): 0}
    static = [eq.lhs.subs(rule) - eq.rhs.subs(rule) for eq in eqs]
    sol = sympy.solve(static, [_x, _u, _f], dict=True)[0]
    x_ss = sympy.factor(sol[_x])
    lesson = {x_e: 0, K_r: 0}
    x_ss_lesson = sympy.factor(x_ss.subs(lesson))
    f_ss = sympy.factor(sol[_f].subs(lesson))
    k_eff = sympy.factor(sympy.cancel(-f_ss / xd))
    return Problem1Result(
        equations=eqs,
        x_ss=x_ss,
        x_ss_lesson=x_ss_lesson,
        f_ss=f_ss,
        K_eff=k_eff,
        K_eff_rigid_limit=sympy.limit(k_eff, K_e, sympy.oo),
        K_eff_soft_limit=sympy.limit(k_eff, K_e, 0),
    )


# ---------------------------------------------------------------------------
# Forward-Euler stability of the virtual mass-spring-damper
# ---------------------------------------------------------------------------

_zeta = sympy.Symbol("zeta", nonnegative=True)
_h = sympy.Symbol("h", positive=True)  # omega_n * T_s
_z = sympy.Symbol("z")


def forward_euler_matrix(zeta: float, h: float) -> np.ndarray:
    """Forward-Euler transition matrix of ``x'' + 2 zeta x' + x = 0``.

    Time is scaled by ``omega_n`` so the step is ``h = omega_n T_s``; state is
    ``(x, x'/omega_n)``. Same eigenvalues as the unscaled
    ``M_d x'' + D_d x' + K_d x = 0`` with ``omega_n = sqrt(K_d/M_d)``,
    ``zeta = D_d / (2 sqrt(K_d M_d))``.

    Parameters
    ----------
    zeta : float
        Damping ratio.
    h : float
        ``omega_n T_s``.

    Returns
    -------
    numpy.ndarray
        ``[[1, h], [-h, 1 - 2 zeta h]]``.
    """
    return np.array([[1.0, h], [-h, 1.0 - 2.0 * zeta * h]])


@functools.lru_cache(maxsize=1)
def euler_jury_conditions() -> dict[str, sympy.Expr]:
    """Jury conditions of the forward-Euler virtual mass-spring-damper.

    Forward Euler of ``M_d x'' + D_d x' + K_d x = 0`` with state ``(x, v)``:
    ``x+ = x + T v``, ``v+ = v + T (-K_d x - D_d v) / M_d``. In terms of
    ``h = omega_n T_s`` and ``zeta`` its characteristic polynomial is
    ``p(z) = z^2 - (2 - 2 zeta h) z + (1 - 2 zeta h + h^2)``; for a
    second-order ``p(z) = z^2 + a_1 z + a_0`` the Jury conditions are
    ``p(1) > 0``, ``p(-1) > 0`` and ``|a_0| < 1``.

    Returns
    -------
    dict of str to sympy.Expr
        ``"p"`` (the polynomial in ``z``), and the expressions that must be
        ``> 0``: ``"p(1)"``, ``"p(-1)"``, ``"1 - a0"``, ``"1 + a0"``.
    """
    T, w = sympy.symbols("T_s omega_n", positive=True)
    md, kd = sympy.symbols("M_d K_d", positive=True)
    dd = 2 * _zeta * sympy.sqrt(kd * md)
    a = sympy.Matrix([[1, T], [-T * kd / md, 1 - T * dd / md]])
    p = sympy.expand((_z * sympy.eye(2) - a).det())
    # omega_n = sqrt(K_d / M_d); h = omega_n T_s.
    p = sympy.expand(p.subs(kd, w**2 * md).subs(T, _h / w))
    a0 = p.subs(_z, 0)
    return {
        "p": sympy.collect(p, _z),
        "p(1)": sympy.factor(p.subs(_z, 1)),
        "p(-1)": sympy.expand(p.subs(_z, -1)),
        "1 - a0": sympy.factor(1 - a0),
        "1 + a0": sympy.expand(1 + a0),
    }


@functools.lru_cache(maxsize=1)
def euler_stability_bound() -> sympy.Piecewise:
    """Exact bound on ``h = omega_n T_s`` for forward-Euler stability.

    Derived from :func:`euler_jury_conditions`: ``p(1) = h^2 > 0`` always;
    ``1 - a0 = h (2 zeta - h) > 0`` gives ``h < 2 zeta``; ``p(-1) =
    h^2 - 4 zeta h + 4`` has real roots ``2 (zeta -+ sqrt(zeta^2 - 1))``
    only for ``zeta >= 1``, and then ``p(-1) > 0`` with ``h < 2 zeta``
    requires ``h < 2 (zeta - sqrt(zeta^2 - 1))``; ``1 + a0 > 0`` is implied
    (both real eigenvalues lie in ``(-1, 1)`` inside that bound).

    Returns
    -------
    sympy.Piecewise
        ``2 zeta`` for ``zeta <= 1``, ``2 (zeta - sqrt(zeta^2 - 1))`` for
        ``zeta > 1``. Stable iff ``0 < h < bound``. The statement
        ``omega_n T_s < 2 zeta`` is therefore the full condition only for
        ``zeta <= 1``.
    """
    jc = euler_jury_conditions()
    complex_branch = [r for r in sympy.solve(jc["1 - a0"], _h) if r != 0]
    if len(complex_branch) != 1:  # pragma: no cover - derivation guard
        raise RuntimeError("unexpected Jury boundary for |a0| < 1")
    h_c = complex_branch[0]
    zr = sympy.Symbol("zeta", positive=True)
    real_roots = sympy.solve(jc["p(-1)"].subs(_zeta, zr), _h)
    # smaller root of p(-1) = 0 (real for zeta >= 1)
    h_r = min(real_roots, key=lambda r: r.subs(zr, 2))
    h_r = h_r.subs(zr, _zeta)
    return sympy.Piecewise((h_c, _zeta <= 1), (sympy.simplify(h_r), True))
