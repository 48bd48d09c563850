"""Intervals of one scenario key over which the closed loop is stable or passive.

The stability and passivity flags of :mod:`compliant.analysis.maps` are
evaluated on a scan of the range (one vectorised batch), every change of a
flag between neighbouring scan points brackets an edge, and all brackets are
refined together by bisection (one batch per step) until each is narrower
than ``rtol`` relative to its ends. The answer is a list of intervals, not one
threshold: admittance control, for instance, can be unstable on a middle band
of environment stiffness only.

A band of the flag narrower than one scan step can be missed (the default
scan has 1025 points, geometric where the range spans two decades or more);
inside one bracket the bisection finds one edge.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from compliant.analysis.maps import (
    PASSIVE_CHUNK,
    check_key,
    evaluate_grid,
    make_axis,
    passive_of,
    passivity_method,
    stability_of,
    validate_value,
)
from compliant.executor import Executor
from compliant.models.batch import ParameterBatch, scenario_value
from compliant.models.parameters import Architecture, ParameterError, Scenario

#: Default relative width of a located edge.
RTOL = 1e-6
#: Default number of scan points.
SCAN = 1025
#: Default range: the scenario's value divided and multiplied by this.
SPAN = 1e3


@dataclass(frozen=True)
class Edge:
    """One located change of a flag along the key.

    Attributes
    ----------
    value : float
        The edge (midpoint of the final bracket), in the key's unit.
    lower, upper : float
        The final bracket: the flag differs at these two values.
    rising : bool
        True if the flag holds above the edge (``upper``), False if below.
    """

    value: float
    lower: float
    upper: float
    rising: bool


@dataclass(frozen=True)
class Limits:
    """Where one key keeps the loop stable and the port passive.

    Attributes
    ----------
    key : str
    architecture : Architecture
    sampled : bool
    range : tuple of float
        ``(lo, hi)`` searched; intervals are clipped to it.
    stable_intervals, passive_intervals : tuple of (lo, hi)
        Closed intervals of the key where the flag holds (passive: None if
        not computed).
    stable_edges, passive_edges : tuple of Edge
    rtol : float
        Relative width of each edge's bracket (0 for an integer key: exact).
    scan_points : int
    log : bool
        Whether the scan (and the bisection) were geometric.
    passivity_method : str or None
    """

    key: str
    architecture: Architecture
    sampled: bool
    range: tuple[float, float]
    stable_intervals: tuple[tuple[float, float], ...]
    passive_intervals: tuple[tuple[float, float], ...] | None
    stable_edges: tuple[Edge, ...]
    passive_edges: tuple[Edge, ...] | None
    rtol: float
    scan_points: int
    log: bool
    passivity_method: str | None = None


def default_range(scenario: Scenario, key: str) -> tuple[float, float]:
    """``(v / 1e3, v * 1e3)`` around the scenario's value ``v`` (integers: ``0..max(10, 4 v)``).

    For ``environment.stiffness`` the scenario's ``stiffness_range`` is
    included. Raises :class:`ParameterError` when no default exists (value 0
    or unset) or it is not allowed for the key.
    """
    kind = check_key(key, scenario, "--param")
    v = scenario_value(scenario, key)
    if kind == "int":
        return 0.0, float(max(10, 4 * int(v)))
    if v is None or v <= 0:
        raise ParameterError(
            f"--param {key} = {v!r}: no default range around it; give --range LO:HI"
        )
    lo, hi = v / SPAN, v * SPAN
    if key == "environment.stiffness":
        r_lo, r_hi = scenario.environment.stiffness_range or (v, v)
        lo, hi = min(lo, r_lo) if r_lo > 0 else lo, max(hi, r_hi)
    for end in (lo, hi):
        try:
            scenario.replace(**{key: end})
        except ParameterError as err:
            raise ParameterError(
                f"--param {key}: the default range {lo:g}:{hi:g} is not "
                f"allowed ({err}); give --range LO:HI"
            ) from None
    return float(lo), float(hi)


def _flags(
    scenario: Scenario,
    arch: Architecture,
    key: str,
    sampled: bool,
    passive: bool,
    executor: Executor | None = None,
) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    """``values -> {"stable": bool array, "passive": bool array}`` (one batch per call)."""

    def fn(values: np.ndarray) -> dict[str, np.ndarray]:
        axis = make_axis(scenario, key, values, what="--param")
        out = {
            "stable": evaluate_grid(
                scenario,
                axis,
                None,
                partial(stability_of, arch=arch, sampled=sampled),
                executor=executor,
            )["stable"]
        }
        if passive:
            out["passive"] = evaluate_grid(
                scenario,
                axis,
                None,
                partial(passive_of, arch=arch, sampled=sampled),
                chunk=PASSIVE_CHUNK,
                executor=executor,
            )["passive"]
        return {k: np.asarray(v, bool) for k, v in out.items()}

    return fn


def _bisect(
    fn: Callable[[np.ndarray], dict[str, np.ndarray]],
    name: str,
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    geometric: bool,
    rtol: float,
) -> list[Edge]:
    """Refine all brackets ``[a, b]`` (flag ``fa`` at ``a``, ``not fa`` at ``b``) together."""
    a, b, fa = a.astype(float).copy(), b.astype(float).copy(), fa.copy()
    for _ in range(200):
        open_ = (b - a) > rtol * np.maximum(np.abs(a), np.abs(b))
        if not open_.any():
            break
        idx = np.nonzero(open_)[0]
        aa, bb = a[idx], b[idx]
        mid = np.where(geometric & (aa > 0), np.sqrt(aa * bb), 0.5 * (aa + bb))
        # Never step onto a bracket end (possible when the bracket is 1 ulp wide).
        mid = np.clip(mid, np.nextafter(aa, bb), np.nextafter(bb, aa))
        fm = fn(mid)[name]
        same = fm == fa[idx]
        a[idx] = np.where(same, mid, aa)
        b[idx] = np.where(same, bb, mid)
    return [
        Edge(float(0.5 * (x + y)), float(x), float(y), bool(not f))
        for x, y, f in zip(a, b, fa, strict=True)
    ]


def _intervals(
    lo: float, hi: float, first: bool, edges: list[Edge]
) -> tuple[tuple[float, float], ...]:
    """Intervals where the flag holds, from its value at ``lo`` and the ordered edges."""
    out: list[tuple[float, float]] = []
    start = lo if first else None
    for e in edges:
        if e.rising:
            start = e.value
        elif start is not None:
            out.append((start, e.value))
            start = None
    if start is not None:
        out.append((start, hi))
    return tuple(out)


def limits(
    scenario: Scenario,
    arch: Architecture | str,
    key: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    sampled: bool = True,
    passive: bool = True,
    rtol: float = RTOL,
    scan: int = SCAN,
    executor: Executor | None = None,
) -> Limits:
    """Intervals of ``key`` in ``[lo, hi]`` where ``arch`` is stable (in contact) and passive.

    Parameters
    ----------
    scenario : Scenario
    arch : Architecture or str
    key : str
        Any numeric scenario key (see :func:`compliant.analysis.maps.parse_axis`).
    lo, hi : float, optional
        The range; default :func:`default_range`.
    sampled : bool
        Sampled-data loop (True) or continuous.
    passive : bool
        Also locate the passivity intervals.
    rtol : float
        Each edge is bracketed to ``(upper - lower) <= rtol * max(|lower|, |upper|)``.
    scan : int
        Scan points before bisection (>= 3).
    executor : Executor, optional
        Where the scan and each bisection step run (:mod:`compliant.executor`;
        default this process). The steps depend on each other: a cluster
        helps the scan, and adds one round trip per step.

    Raises
    ------
    ParameterError
        Unknown or structural key, a bad range, or hardware that cannot run ``arch``.
    """
    arch = Architecture(arch)
    why = scenario.check_architecture(arch)
    if why is not None:
        raise ParameterError(why)
    kind = check_key(key, scenario, "--param")
    if lo is None or hi is None:
        dlo, dhi = default_range(scenario, key)
        lo = dlo if lo is None else lo
        hi = dhi if hi is None else hi
    lo, hi = float(lo), float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise ParameterError(f"--range {lo:g}:{hi:g}: need finite LO < HI")
    if scan < 3:
        raise ParameterError(f"scan = {scan}: need at least 3 points")
    fn = _flags(scenario, arch, key, sampled, passive, executor)
    names = ("stable", "passive") if passive else ("stable",)
    if kind == "int":
        values = np.arange(np.ceil(lo), np.floor(hi) + 1.0)
        if len(values) < 1:
            raise ParameterError(f"--range {lo:g}:{hi:g}: contains no whole number for {key}")
        for end in (values[0], values[-1]):
            validate_value(scenario, key, int(end), "--range")
        flags = fn(values)
        res = {n: _integer_runs(values, flags[n]) for n in names}
        edges = {n: _integer_edges(values, flags[n]) for n in names}
        return _result(
            scenario,
            arch,
            key,
            sampled,
            (float(values[0]), float(values[-1])),
            res,
            edges,
            0.0,
            len(values),
            False,
            passive,
        )
    for end in (lo, hi):
        validate_value(scenario, key, end, "--range")
    geometric = lo > 0 and hi / lo >= 100.0
    xs = np.geomspace(lo, hi, scan) if geometric else np.linspace(lo, hi, scan)
    flags = fn(xs)
    res, edges = {}, {}
    for n in names:
        f = flags[n]
        change = np.nonzero(f[1:] != f[:-1])[0]
        found = (
            _bisect(fn, n, xs[change], xs[change + 1], f[change], geometric, rtol)
            if len(change)
            else []
        )
        edges[n] = tuple(found)
        res[n] = _intervals(lo, hi, bool(f[0]), found)
    return _result(
        scenario, arch, key, sampled, (lo, hi), res, edges, rtol, scan, geometric, passive
    )


def _integer_runs(values: np.ndarray, f: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Runs of consecutive values where ``f`` holds, as ``(first, last)``."""
    out = []
    start = None
    for i, ok in enumerate(f):
        if ok and start is None:
            start = i
        if start is not None and (not ok or i == len(f) - 1):
            last = i if ok else i - 1
            out.append((float(values[start]), float(values[last])))
            start = None
    return tuple(out)


def _integer_edges(values: np.ndarray, f: np.ndarray) -> tuple[Edge, ...]:
    change = np.nonzero(f[1:] != f[:-1])[0]
    return tuple(
        Edge(float(values[i] + 0.5), float(values[i]), float(values[i + 1]), bool(f[i + 1]))
        for i in change
    )


def _result(
    scenario: Scenario,
    arch: Architecture,
    key: str,
    sampled: bool,
    rng: tuple[float, float],
    res: dict,
    edges: dict,
    rtol: float,
    scan: int,
    log: bool,
    passive: bool,
) -> Limits:
    method = passivity_method(ParameterBatch(scenario), arch, sampled) if passive else None
    return Limits(
        key=key,
        architecture=arch,
        sampled=sampled,
        range=rng,
        stable_intervals=res["stable"],
        passive_intervals=res.get("passive"),
        stable_edges=tuple(edges["stable"]),
        passive_edges=tuple(edges["passive"]) if passive else None,
        rtol=rtol,
        scan_points=scan,
        log=log,
        passivity_method=method,
    )


__all__ = ["Edge", "Limits", "default_range", "limits"]
