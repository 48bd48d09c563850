"""The hybrid's continuous loop is the T_s -> 0 limit of its sampled periodic loop.

Reference: the sampled hybrid's own monodromy matrix (exact ZOH of the plant,
the per-sample maps of both phases composed over one period): its dominant
poles ``s = ln(z) / (N T_s)`` must approach the continuous loop's as ``T_s``
shrinks, at first order in ``T_s``. With at least one impedance sample per
period that limit is the PD impedance loop's closed form (characteristic
polynomial ``M_r s^2 + (D_r + D_d + D_e) s + (K_r + K_d + K_e)`` with an ideal
torque loop); with every sample admittance, the admittance loop. The averaged
model it replaces gave ``-14.5 ± 25.2j`` here against the limit ``-4.70 ± 11.3j``.
"""

from __future__ import annotations

import numpy as np
import pytest

from compliant.analysis.loops import closed_loop
from compliant.analysis.rendered import rendered_impedance
from compliant.analysis.summary import analyze_architecture, continuous_poles
from compliant.controllers.hybrid import continuous_limit
from compliant.io.scenario import load
from compliant.models.batch import ParameterBatch
from tests.conftest import EXAMPLES, vary


@pytest.fixture(scope="module")
def unified():
    return load(EXAMPLES / "hybrid_unified.toml")


def dominant_sampled(sc) -> complex:
    cl = closed_loop(ParameterBatch(sc), "hybrid", sampled=True)
    z = np.linalg.eigvals(cl.A).astype(complex)
    z = z[np.abs(z) > 1e-12]
    s = np.log(z) / (cl.period * sc.control.sample_time)
    s = s[s.imag >= 0]
    return complex(s[np.argmax(s.real)])


def pd_poles(sc) -> np.ndarray:
    r, t, e = sc.robot, sc.target, sc.environment
    return np.roots(
        [r.mass, r.damping + t.damping + e.damping, r.stiffness + t.stiffness + e.stiffness]
    )


@pytest.mark.parametrize("K_e", [1e3, 5e4])
def test_sampled_hybrid_poles_approach_the_impedance_loop(unified, K_e):
    sc = vary(unified, environment__stiffness=K_e)
    limit = pd_poles(sc)
    limit = complex(limit[np.argmax(limit.imag)])
    cont = continuous_poles(closed_loop(ParameterBatch(sc), "hybrid", sampled=False).A)
    top = cont[np.argmax(cont.real + 1e-9 * cont.imag)]
    assert complex(top.real, abs(top.imag)) == pytest.approx(limit, rel=1e-9)
    errs = []
    for T in (1e-4, 1e-5, 1e-6):
        errs.append(abs(dominant_sampled(vary(sc, control__sample_time=T)) - limit))
    # First order in T_s: each decade of T_s takes a decade off the error.
    assert errs[0] < 0.01 * abs(limit) * 10
    for a, b in zip(errs, errs[1:], strict=False):
        assert b < 0.15 * a
    assert errs[-1] < 1e-3 * abs(limit)
    # The numbers at T_s = 1e-5, K_e = 1e3: -4.73 ± 11.4j against -4.70 ± 11.3j.
    if K_e == 1e3:
        s5 = dominant_sampled(vary(sc, control__sample_time=1e-5))
        assert s5 == pytest.approx(complex(-4.726, 11.379), abs=2e-3)
        assert limit == pytest.approx(complex(-4.7, 11.3097), abs=1e-3)


def test_full_duty_limit_is_the_admittance_loop(unified):
    sc = vary(unified, control__hybrid_duty=1.0, environment__stiffness=1e3)
    assert continuous_limit(sc).value == "admittance"
    h = closed_loop(ParameterBatch(sc), "hybrid", sampled=False).A
    a = closed_loop(ParameterBatch(sc), "admittance", sampled=False).A
    np.testing.assert_allclose(
        np.sort_complex(continuous_poles(h)), np.sort_complex(continuous_poles(a)), rtol=1e-9
    )


def test_analysis_says_what_the_continuous_hybrid_is(unified):
    d = analyze_architecture(unified, "hybrid").to_dict()
    assert d["continuous"]["model"].startswith(
        "T_s -> 0 limit of the sampled hybrid: the impedance"
    )
    imp = analyze_architecture(unified, "impedance").to_dict()
    assert d["continuous"]["dominant"] == imp["continuous"]["dominant"]
    assert d["continuous"]["stable"] and d["sampled"]["stable"]
    assert imp["continuous"]["model"].startswith("ideal controller")
    # analyze prints the same line next to its table.
    from compliant.cli.analyze import _notes

    lines = _notes({"hybrid": d})
    assert f"hybrid: continuous columns: {d['continuous']['model']}" in lines


def test_harmonic_rendered_impedance_approaches_the_limit(unified):
    # The sampled hybrid's Z_r (fundamental of its periodic response) tends to the
    # limit's continuous Z_r, the PD closed form M_r s + (D_r + D_d) + K_d / s,
    # at first order in T_s: 52 %, 11 %, 1.2 %, 0.12 % at 1e-3 .. 1e-6 s here.
    w = np.array([3.0, 44.0, 300.0])
    r, t = unified.robot, unified.target
    pd = r.mass * 1j * w + r.damping + t.damping + (r.stiffness + t.stiffness) / (1j * w)
    errs = []
    for T in (1e-4, 1e-5, 1e-6):
        sc = vary(unified, control__sample_time=T)
        Z = rendered_impedance(ParameterBatch(sc), "hybrid", sampled=True, omega=w).Z
        errs.append(float(np.abs(Z / pd - 1.0).max()))
    assert errs[-1] < 2e-3
    for a, b in zip(errs, errs[1:], strict=False):
        assert b == pytest.approx(0.1 * a, rel=0.2)
