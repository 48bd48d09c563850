"""A 7-joint arm at 1 kHz in MuJoCo: compliant's multibody run vs a plain Python loop.

Both simulate the Panda surface-following example (Cartesian impedance with the
Franka example's nullspace term, 1 kHz, contact with a 5000 N/m table) for the
same simulated time. The obvious alternative is the loop one writes first:
per sample, Pinocchio for ``J`` and ``g``, the law in numpy with
``np.linalg.pinv`` for the nullspace projector, and the contact force
computed in Python and applied through ``xfrc_applied`` at every MuJoCo step
(four Euler steps per sample, the usual choice to resolve the contact).
compliant runs the same law (:mod:`compliant.controllers.cartesian`, compiled
core), RK4 with the step count its accuracy rule gives, and the contact as a
MuJoCo actuator (no Python per step). Prints CPU seconds per simulated second
(``time.process_time``: the machine is shared, wall time counts other jobs),
the real-time factor of each and the ratio. Both run with BLAS on one thread
(OpenBLAS' idle threads spin and would be counted as the process' CPU time).

Run on one core: ``taskset -c 0 python benchmarks/bench_multibody.py``
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from compliant._threads import single_threaded_blas
from compliant.controllers.cartesian import arm_setup
from compliant.io.scenario import load_any
from compliant.models.parameters import Interface
from compliant.models.reduction import JointServo
from compliant.simulate.multibody import build_mujoco, simulate_arm, substeps_for

ROOT = Path(__file__).resolve().parents[1]
SIMULATED = 2.0  # s


def plain_loop(sc, duration: float, substeps: int = 4) -> float:
    """The first loop one writes (module docstring); returns the final contact force."""
    setup = arm_setup(sc, "impedance")
    arm, contact, base = setup.law.arm, setup.contact, setup.base
    mj = build_mujoco(setup, sc.control.sample_time, substeps)
    m = mj.model
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    d = mujoco.MjData(m)
    q0 = np.array(sc.configuration)
    d.qpos[mj.qpos] = q0
    model, data = arm.model, arm.data()
    fid = arm.frame_id
    K = np.array(sc.target.stiffness)
    D = np.array(sc.target.damping)
    k_ns = sc.nullspace_stiffness
    n_dir = setup.direction
    p_d = base.p + sc.reference.position * n_dir[:3]
    R_d = base.R
    tool = m.site("compliant_tool").id
    body = m.site_bodyid[tool]
    steps = int(round(duration / sc.control.sample_time))
    f = 0.0
    for _ in range(steps):
        q, v = d.qpos[mj.qpos].copy(), d.qvel[mj.dof].copy()
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        oMf = data.oMf[fid]
        e = np.concatenate([oMf.translation - p_d, pin.log3(oMf.rotation @ R_d.T)])
        g = pin.computeGeneralizedGravity(model, data, q)
        N = np.eye(7) - J.T @ np.linalg.pinv(J.T)
        tau = J.T @ (-K * e - D * (J @ v)) + N @ (k_ns * (q0 - q) - 2 * math.sqrt(k_ns) * v) + g
        d.ctrl[mj.joint_actuators] = tau
        for _ in range(substeps):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            p = d.site_xpos[tool]
            x = float(n_dir[:3] @ (p - base.p))
            jac = np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jac, None, tool)
            xdot = float(n_dir[:3] @ (jac @ d.qvel))
            f = 0.0
            if x > contact.position:
                f = -max(0.0, contact.stiffness * (x - contact.position) + contact.damping * xdot)
            d.xfrc_applied[body, :3] = f * n_dir[:3]
            d.xfrc_applied[body, 3:] = np.cross(p - d.xipos[body], f * n_dir[:3])
            mujoco.mj_step(m, d)
    return f


def cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def main() -> None:
    sc = load_any(ROOT / "examples" / "arm_panda_surface.toml")
    simulate_arm(sc, "impedance", duration=0.05)  # compile the law's core once
    plain_loop(sc, 0.05)
    ours, plain = math.inf, math.inf
    with single_threaded_blas():
        for _ in range(3):  # interleaved: a burst of load on the machine hits both alike
            ours = min(ours, cpu(lambda: simulate_arm(sc, "impedance", duration=SIMULATED)))
            plain = min(plain, cpu(lambda: plain_loop(sc, SIMULATED)))
    per_ours, per_plain = ours / SIMULATED, plain / SIMULATED
    print(
        f"compliant multibody run: {per_ours:6.3f} CPU s per simulated s "
        f"({1 / per_ours:5.1f}x faster than real time)"
    )
    print(
        f"plain Python loop:       {per_plain:6.3f} CPU s per simulated s "
        f"({1 / per_plain:5.1f}x faster than real time)"
    )
    print(f"ratio (plain / compliant): {per_plain / per_ours:.1f}x")
    # Cartesian admittance on a joint position interface: the stiff joint servo sets the RK4
    # steps per sample. The obvious alternative: a fixed step rule on the fastest plant mode
    # (omega h <= 0.1, the rule this tool used before) and the law in numpy.
    for label, arm_sc in admittance_cases():
        time_admittance(label, arm_sc)


def time_admittance(label: str, sc) -> None:
    """One admittance case: compliant's run against the fixed step rule with the numpy law."""
    setup = arm_setup(sc, "admittance")
    T = sc.control.sample_time
    samples = int(round(SIMULATED / T)) + 1
    n = substeps_for(setup, sc.configuration, T, samples)
    n_old = omega_h_rule(setup, sc.configuration, T)
    numpy_law = replace(setup, law=replace(setup.law, compiled=False))
    run = simulate_arm(sc, "admittance", duration=SIMULATED)

    def old_way() -> None:
        simulate_arm(sc, "admittance", duration=SIMULATED / 4, substeps=n_old, setup=numpy_law)

    mine, old = math.inf, math.inf
    with single_threaded_blas():
        for _ in range(3):
            mine = min(mine, cpu(lambda: simulate_arm(sc, "admittance", duration=SIMULATED)))
            old = min(old, 4 * cpu(old_way))
    per, per_old = mine / SIMULATED, old / SIMULATED
    print(
        f"{label}: {per:6.3f} CPU s per simulated s ({1 / per:5.1f}x real time, "
        f"{n} RK4 steps per sample, {run.contact_switches} contact switch(es)); "
        f"omega h <= 0.1 ({n_old} steps) and the numpy law: "
        f"{per_old:6.3f} ({1 / per_old:5.2f}x real time); ratio {per_old / per:.1f}x"
    )


#: Franka's joint impedance gains (iamlab-cmu/franka-interface,
#: ``joint_impedance_feedback_controller.h``: ``k_gains_``, ``d_gains_``), as the joint PD servo
#: of a Panda on its joint position interface.
FRANKA_JOINT_GAINS = (
    (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0),
    (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0),
)


def admittance_cases():
    """The Panda surface example on its position interface (7 joints, 1 kHz, Franka's joint
    gains as the servo, a 10 kg / 0.25 kg m^2 virtual mass: it settles on the table after one
    touch; with 2 kg it bounces, and each bounce costs a located switch), and the UR5 example
    (500 Hz)."""
    sc = load_any(ROOT / "examples" / "arm_panda_surface.toml")
    servo = JointServo(np.array(FRANKA_JOINT_GAINS[0]), np.array(FRANKA_JOINT_GAINS[1]))
    panda = replace(
        sc,
        interface=Interface.POSITION,
        joint_servo=servo,
        target=replace(sc.target, mass=(10.0,) * 3 + (0.25,) * 3),
    )
    yield "Panda surface example, admittance on the joint position interface, 1 kHz", panda
    ur5 = load_any(ROOT / "examples" / "arm_ur5_hand_guiding.toml")
    yield "UR5 hand-guiding example, admittance on the joint position interface, 500 Hz", ur5


def omega_h_rule(setup, q, T: float) -> int:
    """``ceil(omega T / 0.1)`` with ``omega`` the fastest of ``sqrt(eig(M^-1 K))`` and
    ``eig(M^-1 D)`` (contact, joint damping and servo): the fixed step rule."""
    arm, contact, servo = setup.law.arm, setup.contact, setup.law.servo
    data = arm.data()
    M = pin.crba(arm.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    J = pin.computeFrameJacobian(arm.model, data, q, arm.frame_id, pin.LOCAL_WORLD_ALIGNED)
    Jn = contact.direction @ J
    K = contact.stiffness * np.outer(Jn, Jn) + np.diag(servo.stiffness)
    D = contact.damping * np.outer(Jn, Jn) + np.diag(arm.damping) + np.diag(servo.damping)
    Minv = np.linalg.inv(M)
    w2 = np.max(np.abs(np.linalg.eigvals(Minv @ K)))
    rate = np.max(np.abs(np.linalg.eigvals(Minv @ D)))
    return max(1, math.ceil(max(math.sqrt(w2), rate) * T / 0.1))


if __name__ == "__main__":
    main()
