"""Tests for compliant.analysis.passivity.

Every reference value names its source.  Closed forms marked "derived by
hand" are derived in the comment next to them from the Colgate-Schenkel
criterion

    b > (T/2) Re{(1 - e^{-jθ}) H(e^{jθ})} / (1 - cos θ),   θ = ωT in [0, π],

using the identities (1 - e^{-jθ}) = 2j sin(θ/2) e^{-jθ/2} and
1 - cos θ = 2 sin^2(θ/2), i.e. RHS = (T/2) [Re H - cot(θ/2) Im H].
"""

import math

import control
import numpy as np
import pytest

from compliant.analysis.passivity import (
    PassivityResult,
    colgate_schenkel,
    discrete_positive_real,
    lmi_passive,
    positive_real,
)

pytestmark = pytest.mark.filterwarnings("error")


def z_of(T):
    return control.tf([1.0, 0.0], [1.0], T)


def virtual_wall(K, B, T):
    z = z_of(T)
    return K + B * (z - 1) / (T * z)


def brute_force_rhs(H, T, n=200_000, zoom=False):
    """The criterion's right-hand side, evaluated naively on n points in (0, π].

    Independent of the implementation: python-control evaluates H, and the
    formula is used exactly as printed (θ = 0 is excluded: 0/0 there).
    ``zoom`` adds a second n-point pass around the grid maximum, for
    narrow peaks.
    """

    def rhs(theta):
        Hz = np.asarray(H(np.exp(1j * theta))).ravel()
        return (T / 2) * np.real((1 - np.exp(-1j * theta)) * Hz) / (1 - np.cos(theta))

    theta = np.linspace(0.0, math.pi, n + 1)[1:]
    values = rhs(theta)
    i = int(np.argmax(values))
    if zoom:
        # second pass: n points across the two grid cells around the maximum
        step = theta[1] - theta[0]
        fine = np.linspace(max(theta[i] - step, step / 1e3), min(theta[i] + step, math.pi), n)
        theta, values = fine, rhs(fine)
        i = int(np.argmax(values))
    return float(values[i]), float(theta[i] / T)


# ---------------------------------------------------------------------------
# Colgate & Schenkel 1997
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "K, B, T",
    [
        (1000.0, 2.0, 1e-3),
        (5e4, 0.0, 1e-3),
        (0.0, 3.0, 1e-3),
        (2e3, 10.0, 2.5e-4),
        (1e5, 0.5, 1e-4),
        (300.0, 1.0, 1e-2),
    ],
)
def test_virtual_wall_closed_form(K, B, T):
    # Colgate & Schenkel 1997 (J. Robotic Systems 14(1)), virtual wall
    # H = K + B (z - 1)/(T z): passive iff b > K T / 2 + B.
    # By hand: RHS(θ) = K T/2 - B cos θ, supremum at θ = π for B > 0.
    res = colgate_schenkel(virtual_wall(K, B, T), damping=1.0)
    assert isinstance(res, PassivityResult)
    assert res.required_damping == pytest.approx(K * T / 2 + B, rel=1e-9)
    assert res.margin == pytest.approx(1.0 - (K * T / 2 + B), rel=1e-9, abs=1e-12)
    if B > 0:
        assert res.critical_frequency == pytest.approx(math.pi / T, rel=1e-9)
    assert res.passive == (1.0 > K * T / 2 + B)
    assert res.method.startswith("Colgate-Schenkel")


@pytest.mark.parametrize("factor, passive", [(1 + 1e-6, True), (1 - 1e-6, False)])
def test_verdict_flips_at_required_damping(factor, passive):
    # Colgate & Schenkel 1997, strict inequality b > K T/2 + B.
    K, B, T = 2e3, 1.5, 1e-3
    res = colgate_schenkel(virtual_wall(K, B, T), damping=factor * (K * T / 2 + B))
    assert res.passive is passive
    assert (res.margin > 0) is passive


def test_tie_is_not_passive_and_flagged():
    # Strict inequality: b == required is reported as not passive, with a note.
    T = 1e-3
    H = control.tf([0.0], [1.0], T)  # H == 0: required damping 0 exactly
    res = colgate_schenkel(H, damping=0.0)
    assert res.required_damping == 0.0
    assert res.passive is False
    assert "marginal" in res.note
    assert colgate_schenkel(H, damping=1e-6).passive is True


@pytest.mark.parametrize("d", [1, 2, 3, 5])
@pytest.mark.parametrize("K, T", [(1000.0, 1e-3), (2e4, 5e-4)])
def test_delayed_spring_exact(d, K, T):
    # Derived by hand: H = K z^-d gives
    #   RHS(θ) = (K T/2)[cos dθ + cot(θ/2) sin dθ] = (K T/2) sin((d+1/2)θ)/sin(θ/2)
    #          = (K T/2)(1 + 2 sum_{k=1}^{d} cos kθ)   (Dirichlet kernel),
    # maximal at θ = 0:  required = (2d + 1) K T / 2 = K T/2 + K t_d, t_d = d T.
    # This is the Diolaiti et al. 2006 (IEEE T-RO 22(2)) style bound
    # b > K T/2 + K t_d + B with B = 0; for a pure spring it is exact.
    H = control.tf([K], [1.0] + [0.0] * d, T)
    res = colgate_schenkel(H, damping=0.0)
    assert res.required_damping == pytest.approx((2 * d + 1) * K * T / 2, rel=1e-9)
    assert res.critical_frequency == pytest.approx(0.0, abs=1e-6 / T)
    brute, _ = brute_force_rhs(H, T)
    assert res.required_damping == pytest.approx(brute, rel=1e-6)
    assert res.required_damping >= brute * (1 - 1e-12)


@pytest.mark.parametrize(
    "K, B, T",
    [(1000.0, 2.0, 1e-3), (1000.0, 0.1, 1e-3), (1e4, 3.0, 1e-3), (5e3, 1.25, 1e-3)],
)
def test_delayed_wall_one_sample(K, B, T):
    # Derived by hand: H = z^-1 (K + B (z - 1)/(T z)).  With c = cos θ,
    #   RHS = (K T/2)(1 + 2c) - B cos 2θ = K T/2 + B + K T c - 2 B c^2,
    # maximised at c* = K T / (4 B) if c* <= 1:
    #   required = K T/2 + B + (K T)^2 / (8 B)       (B >= K T/4),
    #   required = 3 K T/2 - B                       (B <  K T/4, at θ = 0).
    # The additive bound K T/2 + K t_d + B = 3 K T/2 + B (Diolaiti et al.
    # 2006 style) exceeds it by K T - (K T)^2/(8B) > 0 (resp. 2B):
    # sufficient, not exact, once B > 0 and there is a delay.
    z = z_of(T)
    H = (K + B * (z - 1) / (T * z)) / z
    res = colgate_schenkel(H, damping=0.0)
    kt = K * T
    if B >= kt / 4:
        exact = kt / 2 + B + kt**2 / (8 * B)
        assert res.critical_frequency == pytest.approx(math.acos(kt / (4 * B)) / T, rel=1e-6)
    else:
        exact = 1.5 * kt - B
    assert res.required_damping == pytest.approx(exact, rel=1e-9)
    additive = kt / 2 + kt + B
    assert additive > res.required_damping * (1 + 1e-3)
    brute, _ = brute_force_rhs(H, T)
    assert res.required_damping == pytest.approx(brute, rel=1e-6)


@pytest.mark.parametrize(
    "K, B, tau, T",
    [
        (1000.0, 2.0, 5e-3, 1e-3),
        (3000.0, 5.0, 5e-4, 1e-3),
        (1000.0, -1.0, 1e-2, 1e-3),
        (1e4, 20.0, 1.0, 1e-3),  # filter pole at z = 0.999: near the ω -> 0 corner
    ],
)
def test_velocity_filter_closed_form(K, B, tau, T):
    # Derived by hand (same structure as Brown & Colgate 1994/Brown 1995
    # thesis, Appendix A: two conditions depending on the sign of B).
    # Backward-difference velocity through a first-order low-pass,
    #   v_k = β v_{k-1} + α (x_k - x_{k-1})/T,  α = T/(T + τ), β = 1 - α,
    #   H = K + B α (z - 1) / (T (z - β)).
    # With c = cos θ: RHS = K T/2 + B α (β - c)/(1 + β^2 - 2 β c), and
    # (β - c)/(1 + β^2 - 2βc) decreases in c, so
    #   B >= 0: required = K T/2 + B α/(1 + β) = K T/2 + B T/(T + 2τ)  (θ = π)
    #   B <  0: required = K T/2 - B                                    (θ = 0).
    a = T / (T + tau)
    z = z_of(T)
    H = K + B * a * (z - 1) / (T * (z - (1 - a)))
    res = colgate_schenkel(H, damping=0.0)
    exact = K * T / 2 + B * T / (T + 2 * tau) if B >= 0 else K * T / 2 - B
    assert res.required_damping == pytest.approx(exact, rel=1e-9)
    brute, _ = brute_force_rhs(H, T)
    assert res.required_damping == pytest.approx(brute, rel=1e-6)
    assert res.required_damping >= brute * (1 - 1e-12)


@pytest.mark.parametrize("r", [0.999, 0.99999])
def test_resonant_filter_brute_force(r):
    # No closed form: a lightly damped second-order filter (pole radius r)
    # on the spring force plus a one-sample delay; the maximum is a narrow
    # interior peak (width ~ 1 - r rad, narrower than the default grid step
    # for r = 0.99999).  Reference: 200k-point brute-force evaluation plus a
    # 200k-point zoom around its maximum.
    T, K, phi = 1e-3, 2000.0, 0.3
    z = z_of(T)
    a1, a2 = -2 * r * math.cos(phi), r * r
    lp = (1 + a1 + a2) * z**2 / (z**2 + a1 * z + a2)  # unity DC gain
    H = K * lp / z + 1.0 * (z - 1) / (T * z)
    res = colgate_schenkel(H, damping=0.0)
    coarse, _ = brute_force_rhs(H, T)
    brute, w_brute = brute_force_rhs(H, T, zoom=True)
    assert res.required_damping >= coarse
    assert res.required_damping == pytest.approx(brute, rel=1e-9)
    assert res.required_damping >= brute * (1 - 1e-12)
    assert res.critical_frequency == pytest.approx(w_brute, rel=1e-3)


def test_statespace_and_dt_true_agree():
    # Same H three ways: TransferFunction, StateSpace, dt=True + sample_time.
    K, B, T = 1500.0, 1.2, 1e-3
    H = virtual_wall(K, B, T)
    ref = K * T / 2 + B  # Colgate & Schenkel 1997 closed form
    assert colgate_schenkel(control.ss(H), 0.0).required_damping == pytest.approx(ref, rel=1e-9)
    H_true = control.tf(H.num[0][0], H.den[0][0], True)
    res = colgate_schenkel(H_true, 0.0, sample_time=T)
    assert res.required_damping == pytest.approx(ref, rel=1e-9)
    with pytest.raises(ValueError):
        colgate_schenkel(H_true, 0.0)
    with pytest.raises(ValueError):
        colgate_schenkel(H, 0.0, sample_time=2 * T)
    with pytest.raises(ValueError):
        colgate_schenkel(control.tf([1.0, 0.0], [1.0, 1.0]), 0.0)  # continuous
    with pytest.raises(ValueError):
        colgate_schenkel(control.tf([1.0, 0.0, 0.0], [1.0, 0.5], T), 0.0)  # non-causal


def test_unstable_or_negative_stiffness_needs_infinite_damping():
    T = 1e-3
    # Pole outside the unit circle: criterion needs a stable H.
    res = colgate_schenkel(control.tf([1.0, 0.0], [1.0, -1.2], T), damping=1e6)
    assert res.passive is False and res.required_damping == math.inf
    # Pole on the unit circle (discrete integrator of position).
    res = colgate_schenkel(control.tf([T, 0.0], [1.0, -1.0], T), damping=1e6)
    assert res.passive is False and res.required_damping == math.inf
    # Negative spring: the frequency inequality alone gives b > -K T/2, but
    # the quasi-static energy -K x^2/2 is unbounded below; the ω = 0
    # residue condition (as for K >= 0 in Z = D + K/s) rejects it.
    res = colgate_schenkel(control.tf([-1000.0], [1.0], T), damping=1e6)
    assert res.passive is False and res.required_damping == math.inf
    assert "negative static stiffness" in res.note


def _port_energy(H, T, b, theta, n=20_000):
    """Energy into the device port for a piecewise-linear motion.

    Samples x_k = cos(θ k), constant velocity inside each sample period
    (the worst case of the damper's dissipation, Cauchy-Schwarz).  Over a
    period: ∫ f_ext v dt = Δ(m v^2/2) + b Δx^2/T - u_k Δx_k with
    u_k = -(H x)_k held by the ZOH; the kinetic term is bounded and
    dropped (m = 0).  H is simulated by python-control.
    """
    k = np.arange(n + 1)
    x = np.cos(theta * k)
    y = control.forced_response(H, T=k * T, U=x).outputs.ravel()
    dx = np.diff(x)
    return float(np.sum(b * dx**2 / T + y[:-1] * dx))


@pytest.mark.parametrize(
    "make_H",
    [
        lambda T: (1000.0 + 2.0 * (z_of(T) - 1) / (T * z_of(T))) / z_of(T),  # θ* interior
        lambda T: 1000.0 + 2.0 * 0.2 * (z_of(T) - 1) / (T * (z_of(T) - 0.8)),  # θ* = π
    ],
)
def test_energy_simulation_sign(make_H):
    # Sanity check of the sign convention u = -H x and of the criterion:
    # just below the required damping, the critical-frequency motion
    # extracts energy from the port (non-passive); just above, it does not.
    T = 1e-3
    H = make_H(T)
    res = colgate_schenkel(H, damping=0.0)
    theta = res.critical_frequency * T
    e_below = _port_energy(H, T, 0.97 * res.required_damping, theta)
    e_above = _port_energy(H, T, 1.03 * res.required_damping, theta)
    assert e_below < 0 < e_above


# ---------------------------------------------------------------------------
# continuous positive-real test
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "M, D, K",
    [(1.0, 10.0, 100.0), (5.0, 2.0, 0.0), (0.2, 50.0, 1e4), (2.0, 1e-3, 400.0), (10.0, 3.0, 1e6)],
)
def test_target_impedance_is_positive_real(M, D, K):
    # Lesson Problem 3 / physics.md §1: Z_d(s) = M s + D + K/s
    # = (M s^2 + D s + K)/s (improper), Re Z(jω) = D exactly.
    Z = control.tf([M, D, K], [1.0, 0.0]) if K else control.tf([M, D], [1.0])
    res = positive_real(Z)
    assert res.passive is True
    assert res.margin == pytest.approx(D, rel=1e-9)
    assert res.method == "positive-real frequency test"


def test_negative_stiffness_impedance_is_not_positive_real():
    # Z = M s + D + K/s with K < 0: Re Z = D > 0 everywhere, but the pole at
    # s = 0 has residue K < 0 (Anderson & Vongpanitlerd Thm 2.7.2, cond. 2).
    res = positive_real(control.tf([1.0, 2.0, -5.0], [1.0, 0.0]))
    assert res.passive is False
    assert res.margin == pytest.approx(2.0, rel=1e-9)
    assert "residue" in res.note


def test_mass_with_negative_damping_is_not_passive():
    # Admittance Y = 1/(M s + D) with D < 0: pole at s = -D/M > 0.
    res = positive_real(control.tf([1.0], [2.0, -0.5]))
    assert res.passive is False
    assert "right half plane" in res.note


def test_nonminimum_phase_example():
    # By hand: G = (s - 1)/(s + 2): Re G(jω) = (ω^2 - 2)/(ω^2 + 4),
    # minimum -1/2 at ω = 0.
    res = positive_real(control.tf([1.0, -1.0], [1.0, 2.0]))
    assert res.passive is False
    assert res.margin == pytest.approx(-0.5, rel=1e-9)
    assert res.critical_frequency == pytest.approx(0.0, abs=1e-9)


def test_relative_degree_two():
    # By hand: G = 1/(s + 1)^2: Re G(jω) = (1 - ω^2)/(1 + ω^2)^2,
    # minimum -1/8 at ω = sqrt(3).
    res = positive_real(control.tf([1.0], [1.0, 2.0, 1.0]))
    assert res.passive is False
    assert res.margin == pytest.approx(-0.125, rel=1e-9)
    assert res.critical_frequency == pytest.approx(math.sqrt(3.0), rel=1e-6)


@pytest.mark.parametrize(
    "num, den, passive",
    [
        ([1.0, 0.0], [1.0, 0.0, 4.0], True),  # s/(s^2+4): residues 1/2 at ±2j
        ([-1.0, 0.0], [1.0, 0.0, 4.0], False),  # residues -1/2, Re G = 0 everywhere
        ([1.0], [1.0, 0.0, 0.0], False),  # 1/s^2: double pole at 0
        ([1.0, 0.0, 1.0], [1.0], False),  # s^2 + 1: degree excess 2
        ([-1.0, 1.0, 0.0], [1.0, 1.0], False),  # pole at infinity, residue -1
        ([1.0, 1.0], [1.0, 1.0], True),  # 1 after cancellation
    ],
)
def test_imaginary_axis_and_infinity_conditions(num, den, passive):
    # Anderson & Vongpanitlerd 1973 Thm 2.7.2: jω-axis poles (incl. s = inf)
    # simple with real positive residue.
    assert positive_real(control.tf(num, den)).passive is passive


@pytest.mark.parametrize("D, passive", [(1e-6, True), (-1e-6, False)])
def test_lightly_damped_admittance(D, passive):
    # Y = s/(M s^2 + D s + K), admittance of a mass-spring-damper:
    # by hand Re Y(jω) = D ω^2 / |K - M ω^2 + j D ω|^2, sign of D; the
    # poles sit 1e-7 from the axis, so the grid must resolve the resonance.
    res = positive_real(control.tf([1.0, 0.0], [5.0, D, 1e4]))
    assert res.passive is passive
    if not passive:
        # minimum at resonance ω = sqrt(K/M): Re Y = 1/D
        assert res.margin == pytest.approx(1.0 / D, rel=1e-6)
        assert res.critical_frequency == pytest.approx(math.sqrt(1e4 / 5.0), rel=1e-9)


def test_statespace_and_omega_grid():
    # Same G as TransferFunction and StateSpace, and on a user grid.
    G = control.tf([1.0, 3.0], [1.0, 2.0, 5.0])
    r_tf = positive_real(G)
    r_ss = positive_real(control.ss(G))
    r_w = positive_real(G, omega=np.logspace(-2, 3, 500))
    assert r_tf.passive == r_ss.passive == r_w.passive
    assert r_ss.margin == pytest.approx(r_tf.margin, rel=1e-6, abs=1e-12)
    assert r_w.margin == pytest.approx(r_tf.margin, rel=1e-6, abs=1e-12)
    with pytest.raises(ValueError):
        positive_real(control.tf([1.0], [1.0, 0.5], 0.01))


def _random_stable(rng, n, dt=0):
    A = rng.normal(size=(n, n))
    if dt:
        A = A * rng.uniform(0.2, 0.95) / max(abs(np.linalg.eigvals(A)))
    else:
        A = A - (max(np.linalg.eigvals(A).real) + rng.uniform(0.2, 2.0)) * np.eye(n)
    B = rng.normal(size=(n, 1))
    C = 2.0 * rng.normal(size=(1, n))
    D = np.array([[rng.uniform(0.0, 1.0)]])
    return control.ss(A, B, C, D, dt)


@pytest.mark.parametrize("dt", [0, 0.01])
def test_agrees_with_control_ispassive(dt):
    # Reference: python-control's KYP/LMI test (McCourt & Antsaklis 2013),
    # on random stable proper systems; margins within 1e-6 of 0 skipped.
    pytest.importorskip("cvxopt")
    rng = np.random.default_rng(12345 + int(dt * 1000))
    verdicts = []
    for _ in range(20):
        sys = _random_stable(rng, int(rng.integers(1, 4)), dt)
        res = discrete_positive_real(sys) if dt else positive_real(sys)
        if abs(res.margin) < 1e-6:
            continue
        assert res.passive == lmi_passive(sys) == control.ispassive(sys)
        verdicts.append(res.passive)
    assert verdicts.count(True) >= 3 and verdicts.count(False) >= 3


def test_lmi_passive_edge_cases():
    assert lmi_passive(control.tf([2.0], [1.0])) is True  # static gain D = 2
    assert lmi_passive(control.tf([-2.0], [1.0])) is False
    with pytest.raises(ValueError):
        lmi_passive(control.tf([1.0, 0.0, 1.0], [1.0, 1.0]))


# ---------------------------------------------------------------------------
# discrete positive-real test
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "num, den, passive, margin, omega_c",
    [
        # 1 + 0.5 z^-1: Re = 1 + 0.5 cos θ, min 0.5 at θ = π.
        ([1.0, 0.5], [1.0, 0.0], True, 0.5, "nyq"),
        # z^-1: Re = cos θ, min -1 at θ = π.
        ([1.0], [1.0, 0.0], False, -1.0, "nyq"),
        # z/(z - 1) (accumulator): Re = 1/2 on the circle; pole z = 1, r = 1.
        ([1.0, 0.0], [1.0, -1.0], True, 0.5, None),
        # 1/(z - 1): Re = -1/2 on the circle.
        ([1.0], [1.0, -1.0], False, -0.5, None),
        # (z + 1)/(z - 1) (bilinear image of 1/s): Re = 0, r/p = 2 > 0.
        ([1.0, 1.0], [1.0, -1.0], True, 0.0, None),
        # (z - 1)/(z + 1) (bilinear image of s): pole -1, r = -2, r/p = 2.
        ([1.0, -1.0], [1.0, 1.0], True, 0.0, None),
        # -(z + 1)/(z - 1): Re = 0 but residue -2 < 0.
        ([-1.0, -1.0], [1.0, -1.0], False, 0.0, None),
    ],
)
def test_discrete_hand_examples(num, den, passive, margin, omega_c):
    # Hitz & Anderson 1969 conditions; values derived by hand on z = e^{jθ}.
    T = 0.01
    res = discrete_positive_real(control.tf(num, den, T))
    assert res.passive is passive
    assert res.margin == pytest.approx(margin, rel=1e-6, abs=1e-6)
    if omega_c == "nyq":
        assert res.critical_frequency == pytest.approx(math.pi / T, rel=1e-9)


def test_discrete_unstable_and_improper():
    T = 0.01
    res = discrete_positive_real(control.tf([1.0, 0.0], [1.0, -2.0], T))
    assert res.passive is False and "outside" in res.note
    res = discrete_positive_real(control.tf([1.0, 0.0, 0.0], [1.0, 0.5], T))
    assert res.passive is False and "improper" in res.note
    with pytest.raises(ValueError):
        discrete_positive_real(control.tf([1.0], [1.0, 1.0]))
    # dt=True: T = 1, frequencies in rad/sample (Re = 1 + 0.5 cos θ, min at π)
    res = discrete_positive_real(control.tf([1.0, 0.5], [1.0, 0.0], True))
    assert res.passive and res.critical_frequency == pytest.approx(math.pi)
    with pytest.raises(ValueError):
        discrete_positive_real(control.tf([1.0], [1.0, 0.5], T), omega=[2 * math.pi / T])


def test_frequency_response_in_slices_equals_one_stacked_solve(monkeypatch):
    # Many points x frequencies x states are solved in slices (bounded memory: 256
    # points of a 100-sample delay would stack 40 GB); each matrix is solved as in
    # the single stack, so the values are the same.
    from compliant.analysis import port

    rng = np.random.default_rng(3)
    n, P, F = 6, 5, 40
    A = rng.normal(size=(P, n, n)) - 3 * np.eye(n)
    B = rng.normal(size=(P, n, 1))
    C = rng.normal(size=(1, n))
    D = rng.normal(size=(1, 1))
    s = np.broadcast_to(1j * np.geomspace(0.1, 100.0, F), (P, F))
    whole = port._freq_response(A, B, C, D, s)
    for budget in (F * n * n * 16.0 * 2, n * n * 16.0 * 3):  # points, then frequencies
        monkeypatch.setattr(port, "SOLVE_BYTES", budget)
        np.testing.assert_array_equal(port._freq_response(A, B, C, D, s), whole)
    ref = C @ np.linalg.solve(s[..., None, None] * np.eye(n) - A[:, None], B[:, None])
    np.testing.assert_allclose(whole, ref[..., 0, 0] + D[0, 0], rtol=1e-12)
