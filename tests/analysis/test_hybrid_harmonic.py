"""The hybrid's rendered impedance from its periodic sampled loop, against simulation.

Reference: an independent time-domain simulation of the hybrid law in free space
(Ott, Mukherjee and Nakamura, ICRA 2010: ``n`` admittance samples, then
impedance, every ``N``; bumpless tracking ``x_c <- x_hat + u_imp / Kp``,
``v_c <- v_hat`` while impedance is active; docs/conventions.md for the laws,
the timing of a sample and the exact ZOH of the virtual mass-spring-damper),
written from those texts and not importing the library's controllers or loops.
The port is driven by a held sinusoidal force ``f_k = F e^{jw k T_s}`` (the
real and imaginary parts run separately); the steady-state mean velocity over
each sample, ``(x[k+1] - x[k]) / T_s``, is fitted by least squares on the
harmonics ``w + 2 pi m / (N T_s)``; ``Z_r = F / V_0`` with ``V_0`` the
fundamental. docs/conventions.md ("Rendered impedance") defines the pair.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from compliant.analysis.rendered import rendered_impedance
from compliant.io.scenario import load
from compliant.models.batch import ParameterBatch
from tests.conftest import EXAMPLES, vary


def simulate_port(sc, omega: float, settle: float = 4.0, window: int = 400) -> complex:
    """``Z_r = F / V_0`` of the hybrid driven by ``f_k = Re or Im e^{jw k T_s}`` (N s/m)."""
    r, t, c = sc.robot, sc.target, sc.control
    T, N = c.sample_time, c.hybrid_period
    n = int(round(c.hybrid_duty * N))
    Kp, Kv = r.position_loop.stiffness, r.position_loop.damping
    wt = 2.0 * math.pi * r.torque_loop.bandwidth_hz
    wc = 2.0 * math.pi * sc.force_sensor.cutoff_hz
    a_f = math.exp(-wc * T) if wc > 0 else 0.0
    # Plant [x, v, u] with inputs [u_cmd, f] held over the sample (u = u_cmd when ideal).
    if wt > 0:
        Ac = np.array(
            [[0, 1, 0], [-r.stiffness / r.mass, -r.damping / r.mass, 1 / r.mass], [0, 0, -wt]]
        )
        Bc = np.array([[0, 0], [0, 1 / r.mass], [wt, 0]])
    else:
        Ac = np.array([[0, 1], [-r.stiffness / r.mass, -r.damping / r.mass]])
        Bc = np.array([[0, 0], [1 / r.mass, 1 / r.mass]])
    m = Ac.shape[0]
    E = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((2, m + 2))]]) * T)
    Phi, Gam = E[:m, :m], E[:m, m:]
    # Virtual M_d a + D_d v + K_d x = f_hat (references 0), exact ZOH, force held.
    Av = np.array([[0, 1], [-t.stiffness / t.mass, -t.damping / t.mass]])
    Mv = np.zeros((3, 3))
    Mv[:2, :2], Mv[1, 2] = Av, 1 / t.mass
    Ev = scipy.linalg.expm(Mv * T)
    Phv, Gav = Ev[:2, :2], Ev[:2, 2]
    K = int(round(settle / T)) + window
    out = []
    for part in (np.real, np.imag):
        f = part(np.exp(1j * omega * T * np.arange(K)))
        p = np.zeros(m)
        zc = np.zeros(2)
        x_prev, fh = 0.0, 0.0
        v = np.empty(K)
        for k in range(K):
            x = p[0]
            vh = (x - x_prev) / T
            fh = a_f * fh + (1 - a_f) * f[k]
            if k % N < n:  # admittance: advance the virtual state, servo to it
                zc = Phv @ zc + Gav * fh
                u = Kp * (zc[0] - x) + Kv * (zc[1] - vh)
            else:  # impedance PD, the virtual state tracks the robot
                u = -t.stiffness * x - t.damping * vh
                zc = np.array([x + u / Kp, vh])
            p = Phi @ p + Gam @ np.array([u, f[k]])
            v[k] = (p[0] - x) / T
            x_prev = x
        out.append(v)
    vz = out[0] + 1j * out[1]  # response to e^{jw k T}
    k = np.arange(K - window, K)
    harm = omega + 2 * math.pi * np.arange(N) / (N * T)
    basis = np.exp(1j * np.outer(k * T, harm))
    coef = np.linalg.lstsq(basis, vz[k], rcond=None)[0]
    return 1.0 / complex(coef[0])


@pytest.fixture(scope="module")
def unified():
    return load(EXAMPLES / "hybrid_unified.toml")


CASES = {
    "unified": {},
    "lag+filter": {
        "robot__torque_loop__bandwidth_hz": 200.0,
        "force_sensor__cutoff_hz": 100.0,
        "control__hybrid_period": 7,
        "control__hybrid_duty": 0.3,
    },
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_harmonic_impedance_matches_simulation(unified, case):
    sc = vary(unified, **CASES[case])
    w = np.array([3.0, 44.0, 300.0])
    Z = rendered_impedance(ParameterBatch(sc), "hybrid", sampled=True, omega=w).Z
    for wi, zi in zip(w, Z, strict=True):
        zs = simulate_port(sc, float(wi))
        assert abs(zi / zs - 1.0) < 1e-3, (wi, zi, zs)


def test_apparent_mass_matches_simulation(unified):
    # Ott's example: the average of the two laws claimed 1.95 kg; the periodic loop
    # renders 4.89 kg at w_M = 44 rad/s (impedance alone 9.96, admittance 1.89).
    r = rendered_impedance(ParameterBatch(unified), "hybrid", sampled=True)
    w_m = r.mass_frequency
    assert w_m == pytest.approx(2 * 22.0)
    w0 = 0.5
    k1, k2 = ((1j * w * simulate_port(unified, w, window=2000)).real for w in (w0, 2 * w0))
    k_lf = (4 * k1 - k2) / 3
    m_sim = (simulate_port(unified, w_m).imag + k_lf / w_m) / w_m
    assert r.low_frequency_stiffness == pytest.approx(k_lf, rel=2e-3)
    assert r.apparent_mass == pytest.approx(m_sim, rel=2e-3)
    assert r.apparent_mass == pytest.approx(4.892, abs=5e-3)


@pytest.mark.parametrize(("duty", "pure"), [(0.0, "impedance"), (1.0, "admittance")])
def test_duty_limits_give_the_pure_laws_sampled_impedance(unified, duty, pure):
    sc = vary(unified, control__hybrid_duty=duty)
    w = np.geomspace(0.1, 3000.0, 40)
    h = rendered_impedance(ParameterBatch(sc), "hybrid", sampled=True, omega=w)
    p = rendered_impedance(ParameterBatch(sc), pure, sampled=True, omega=w)
    np.testing.assert_allclose(h.Z, p.Z, rtol=1e-7)
    assert h.apparent_mass == pytest.approx(p.apparent_mass, rel=1e-7)


def test_a_sinusoidal_motion_needs_a_different_fundamental_force(unified):
    # docs/conventions.md: for a periodic port the zero-shift terms of the harmonic
    # admittance and impedance are not reciprocal. Held forces that make the mean
    # velocity exactly V e^{jw k T_s} are G^-1 phi V per period; their fundamental
    # over V is (1/P) phi^H G^-1 phi, against 1 / ((1/P) phi^H G phi) here.
    from compliant.analysis.rendered import lifted_energy_port

    L = lifted_energy_port(ParameterBatch(unified), "hybrid")
    w, P, T = 44.0, L.period, L.sample_time
    z = np.exp(1j * w * P * T)
    G = L.C @ np.linalg.solve(z * np.eye(L.A.shape[0]) - L.A, L.B) + L.D
    phi = np.exp(1j * w * T * np.arange(P))
    z_motion = complex(np.conj(phi) @ np.linalg.solve(G, phi)) / P
    z_force = 1.0 / complex(L.fundamental(np.array([w]))[0])
    assert z_force == pytest.approx(simulate_port(unified, w), rel=1e-3)
    assert abs(z_motion / z_force - 1.0) > 0.2
    # Time-invariant (duty 0): the two agree.
    L0 = lifted_energy_port(ParameterBatch(vary(unified, control__hybrid_duty=0.0)), "hybrid")
    G0 = L0.C @ np.linalg.solve(z * np.eye(L0.A.shape[0]) - L0.A, L0.B) + L0.D
    z0 = complex(np.conj(phi) @ np.linalg.solve(G0, phi)) / P
    assert z0 == pytest.approx(1.0 / complex(L0.fundamental(np.array([w]))[0]), rel=1e-9)
