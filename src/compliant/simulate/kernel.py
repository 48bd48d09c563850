"""The one compiled sampled-data loop that runs every architecture, batched.

Numba-compiled; pure numerics. Per variant ``b`` and sample ``k``:

1. sample the plant at ``t_k``: ``x, v`` and the contact force ``f_ext``;
2. sensor: ``f = f_ext + bias + noise[k]``; measurements
   ``m = [x, v, f, x_d, v_d, a_d]``; with the passivity controller on, the
   observer's energy is updated with the sample just ended and, if it is in
   deficit, a damping force ``phi = -alpha v_hat`` is added to ``f`` (the law
   measures it) and, in step 4, to the applied command (the actuator applies it);
3. the scheduled phase's law: ``y = C q + D m``; clip the virtual velocity;
   command ``w = E y``; torque command limit; ``q <- A q + B m`` (the clipped
   velocity written back);
4. delay line: the command computed ``d`` samples ago becomes the held input;
5. advance the plant exactly over ``[t_k, t_{k+1})`` in its current mode,
   locating each mode switch (contact onset/release, servo saturation) by
   binary refinement with the precomputed transitions ``E[m, j]`` of length
   ``T_s / 2**j``;
6. stop the variant if it left ``divergence_limit`` or became non-finite.

Array layout: plant transitions ``E[b, mode, level, n_a, n_a]`` acting on
``s = [p; w; 1]``; controller matrices ``A[b, phase]`` etc.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from compliant._aot import dispatch

#: Column order of the recorded trajectory.
COLUMNS = ("t", "x", "v", "f_ext", "u", "x_c", "v_c", "contact")
#: Extra recorded columns: the passivity observer's energy (J) and the damping
#: its controller injected (N s/m); zero when the passivity controller is off.
EXTRA = ("observed_energy", "pc_damping")

# Per-variant scalar parameters, columns of ``par``.
P_XE, P_KE, P_DE, P_KP, P_KV, P_FSERVO, P_VLIM, P_FCMD, P_BIAS, P_DIV, P_X0 = range(11)
# Passivity observer and controller: on, K_d, damping limit, T_s, rounding floor,
# D_r, M_r - M_s (kinetic energy above storage).
P_PC, P_KD, P_ALPHA, P_T, P_EPS, P_DR, P_MEX = range(11, 18)
N_PAR = 18


@nb.njit(cache=True, inline="always")
def _mode(s, par, n_p, servo_sat):
    x = s[0]
    v = s[1]
    pen = x - par[P_XE]
    contact = 1 if (pen > 0.0 and par[P_KE] * pen + par[P_DE] * v > 0.0) else 0
    sat = 0
    if servo_sat:
        us = par[P_KP] * (s[n_p] - x) + par[P_KV] * (s[n_p + 1] - v)
        if us > par[P_FSERVO]:
            sat = 1
        elif us < -par[P_FSERVO]:
            sat = 2
    return 2 * sat + contact


@nb.njit(cache=True, inline="always")
def _matvec(M, s, out, n):
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * s[j]
        out[i] = acc


@nb.njit(cache=True)
def _advance(s, tmp, Etr, par, n_p, n_a, levels, servo_sat):
    """Advance ``s`` over one sample, locating mode switches; returns switch count."""
    total = 1 << levels
    done = 0
    m = _mode(s, par, n_p, servo_sat)
    switches = 0
    guard = 0
    while done < total:
        rem = total - done
        j = 0
        while (1 << (levels - j)) > rem:
            j += 1
        while True:
            _matvec(Etr[m, j], s, tmp, n_a)
            m2 = _mode(tmp, par, n_p, servo_sat)
            guard += 1
            if m2 == m or j == levels or guard > 16 * levels:
                for i in range(n_a):
                    s[i] = tmp[i]
                done += 1 << (levels - j)
                if m2 != m:
                    switches += 1
                    m = m2
                break
            j += 1
    return switches


@nb.njit(cache=True)
def _actuator_force(s, par, n_p, torque, torque_loop, servo_sat):
    if torque:
        return s[2] if torque_loop else s[n_p]
    us = par[P_KP] * (s[n_p] - s[0]) + par[P_KV] * (s[n_p + 1] - s[1])
    if servo_sat:
        if us > par[P_FSERVO]:
            us = par[P_FSERVO]
        elif us < -par[P_FSERVO]:
            us = -par[P_FSERVO]
    return us


@nb.njit(cache=True, inline="always")
def _f_ext(s, par):
    pen = s[0] - par[P_XE]
    if pen > 0.0:
        f = par[P_KE] * pen + par[P_DE] * s[1]
        if f > 0.0:
            return -f
    return 0.0


@nb.njit(cache=True)
def _run_one(
    b,
    Etr,
    par,
    Ac,
    Bc,
    Cc,
    Dc,
    Ec,
    clip_out,
    clip_state,
    schedule,
    delay,
    refs,
    noise,
    p0,
    q0,
    w_idle,
    n_p,
    n_w,
    torque,
    torque_loop,
    servo_sat,
    ixc,
    record,
    traj,
    summary,
    windows,
):
    n_q = Ac.shape[2]
    n_y = Cc.shape[2]
    n_a = n_p + n_w + 1
    levels = Etr.shape[2] - 1
    N = refs.shape[0]
    s = np.zeros(n_a)
    tmp = np.zeros(n_a)
    q = np.zeros(n_q)
    qn = np.zeros(n_q)
    y = np.zeros(n_y)
    m = np.zeros(6)
    wbuf = np.zeros((delay + 1, n_w))
    for i in range(n_p):
        s[i] = p0[i]
    for i in range(n_w):
        s[n_p + i] = w_idle[i]
        for r in range(delay + 1):
            wbuf[r, i] = w_idle[i]
    s[n_a - 1] = 1.0
    for i in range(n_q):
        q[i] = q0[i]
    period = schedule.shape[0]
    has_noise = noise.shape[1] > 0
    peak = 0.0
    diverged = -1
    w1lo, w1hi, w2lo, w2hi = windows[0], windows[1], windows[2], windows[3]
    amin1 = np.inf
    amax1 = -np.inf
    amin2 = np.inf
    amax2 = -np.inf
    fmin1 = np.inf
    fmax1 = -np.inf
    fmin2 = np.inf
    fmax2 = -np.inf
    switches = 0
    last = 0
    xlo = np.inf
    xhi = -np.inf
    pc = par[P_PC] > 0.0
    energy = 0.0
    u_pc = 0.0
    x_pc = p0[0]
    v_pc = 0.0
    xd_pc = refs[0, 1]
    for k in range(N):
        x = s[0]
        v = s[1]
        f = _f_ext(s, par)
        m[0] = x
        m[1] = v
        m[2] = f + par[P_BIAS] + (noise[b, k] if has_noise else 0.0)
        m[3] = refs[k, 1]
        m[4] = refs[k, 2]
        m[5] = refs[k, 3]
        ph = schedule[k % period]
        alpha = 0.0
        phi = 0.0
        if pc and k > 0:
            # Passivity observer (Hannaford and Ryu 2002) at the robot port, from the
            # robot's exact energy balance (docs/passivity-controller.md): over each
            # sample, with dx = x[k] - x[k-1] and the anchor x_d held,
            #   -u dx                       work of the held actuator force (exact)
            #   + D_r dx**2 / T_s           physical damping, a lower bound (Cauchy-Schwarz)
            #   - K_d dx (x[k-1] + dx/2 - x_d)   target-spring storage
            #   + (M_r - M_s)/2 (v[k]**2 - v[k-1]**2)  kinetic energy above storage.
            dx = x - x_pc
            energy += (
                -u_pc * dx
                + par[P_DR] * dx * dx / par[P_T]
                - par[P_KD] * dx * (x_pc + 0.5 * dx - xd_pc)
                + 0.5 * par[P_MEX] * (v * v - v_pc * v_pc)
            )
            vh = dx / par[P_T]
            if energy < -par[P_EPS] and vh != 0.0:
                # Controller: the damping that dissipates the deficit over the coming
                # sample, limited. Its force -alpha vh acts as a damper added to the
                # environment would: the actuator applies it and the law measures it.
                alpha = min(-energy / (par[P_T] * vh * vh), par[P_ALPHA])
                phi = -alpha * vh
                m[2] += phi
        for i in range(n_y):
            acc = 0.0
            for j in range(n_q):
                acc += Cc[b, ph, i, j] * q[j]
            for j in range(6):
                acc += Dc[b, ph, i, j] * m[j]
            y[i] = acc
        co = clip_out[ph]
        if co >= 0:
            if y[co] > par[P_VLIM]:
                y[co] = par[P_VLIM]
            elif y[co] < -par[P_VLIM]:
                y[co] = -par[P_VLIM]
        slot = k % (delay + 1)
        for i in range(n_w):
            acc = 0.0
            for j in range(n_y):
                acc += Ec[b, ph, i, j] * y[j]
            if torque:
                if acc > par[P_FCMD]:
                    acc = par[P_FCMD]
                elif acc < -par[P_FCMD]:
                    acc = -par[P_FCMD]
            wbuf[slot, i] = acc
        for i in range(n_q):
            acc = 0.0
            for j in range(n_q):
                acc += Ac[b, ph, i, j] * q[j]
            for j in range(6):
                acc += Bc[b, ph, i, j] * m[j]
            qn[i] = acc
        cs = clip_state[ph]
        if cs >= 0:
            qn[cs] = y[co]
        for i in range(n_q):
            q[i] = qn[i]
        # The command computed d samples ago is applied now.
        src = (k + 1) % (delay + 1) if delay > 0 else slot
        if k >= delay:
            for i in range(n_w):
                s[n_p + i] = wbuf[src, i]
        if pc:
            if alpha > 0.0:
                s[n_p] += phi
                if s[n_p] > par[P_FCMD]:
                    s[n_p] = par[P_FCMD]
                elif s[n_p] < -par[P_FCMD]:
                    s[n_p] = -par[P_FCMD]
            u_pc = s[n_p]
            x_pc = x
            v_pc = v
            xd_pc = refs[k, 1]
        u = _actuator_force(s, par, n_p, torque, torque_loop, servo_sat)
        xlo = min(xlo, x)
        xhi = max(xhi, x)
        af = abs(f)
        if af > peak:
            peak = af
        strobe = k % period == 0  # a periodic (hybrid) loop is judged once per period
        if strobe and k >= w1lo and k < w1hi:
            amin1 = min(amin1, x)
            amax1 = max(amax1, x)
            fmin1 = min(fmin1, f)
            fmax1 = max(fmax1, f)
        elif strobe and k >= w2lo and k < w2hi:
            amin2 = min(amin2, x)
            amax2 = max(amax2, x)
            fmin2 = min(fmin2, f)
            fmax2 = max(fmax2, f)
        if record:
            traj[b, k, 0] = refs[k, 0]
            traj[b, k, 1] = x
            traj[b, k, 2] = v
            traj[b, k, 3] = f
            traj[b, k, 4] = u
            if ixc >= 0:
                traj[b, k, 5] = y[ixc]
                traj[b, k, 6] = y[ixc + 1]
            else:
                traj[b, k, 5] = refs[k, 1]
                traj[b, k, 6] = refs[k, 2]
            traj[b, k, 7] = 1.0 if f < 0.0 else 0.0
            traj[b, k, 8] = energy
            traj[b, k, 9] = alpha
        last = k
        if k == N - 1:
            break
        switches += _advance(s, tmp, Etr[b], par, n_p, n_a, levels, servo_sat)
        bad = False
        for i in range(n_p):
            if not np.isfinite(s[i]):
                bad = True
        if bad or abs(s[0] - par[P_X0]) > par[P_DIV]:
            diverged = k + 1
            break
    summary[b, 0] = diverged
    summary[b, 1] = last
    summary[b, 2] = s[0] if diverged < 0 else np.nan
    summary[b, 3] = _f_ext(s, par) if diverged < 0 else np.nan
    summary[b, 4] = peak
    summary[b, 5] = amax1 - amin1
    summary[b, 6] = amax2 - amin2
    summary[b, 7] = fmax1 - fmin1
    summary[b, 8] = fmax2 - fmin2
    summary[b, 9] = switches
    summary[b, 10] = xlo
    summary[b, 11] = xhi


#: Columns of the per-variant summary.
SUMMARY = (
    "diverged_step",
    "last_step",
    "final_x",
    "final_f",
    "peak_force",
    "x_range_1",
    "x_range_2",
    "f_range_1",
    "f_range_2",
    "switches",
    "x_min",
    "x_max",
)


@nb.njit(cache=True, parallel=True)
def run_batch(
    Etr,
    par,
    Ac,
    Bc,
    Cc,
    Dc,
    Ec,
    clip_out,
    clip_state,
    schedule,
    delay,
    refs,
    noise,
    p0,
    q0,
    w_idle,
    n_p,
    n_w,
    torque,
    torque_loop,
    servo_sat,
    ixc,
    record,
    traj,
    summary,
    windows,
):
    """Run every variant of a batch; fills ``traj`` (if ``record``) and ``summary``."""
    for b in nb.prange(Etr.shape[0]):
        _run_one(
            b,
            Etr,
            par[b],
            Ac,
            Bc,
            Cc,
            Dc,
            Ec,
            clip_out,
            clip_state,
            schedule,
            delay,
            refs,
            noise,
            p0[b],
            q0[b],
            w_idle[b],
            n_p,
            n_w,
            torque,
            torque_loop,
            servo_sat,
            ixc,
            record,
            traj,
            summary,
            windows,
        )


@nb.njit(cache=True)
def run_serial(
    Etr,
    par,
    Ac,
    Bc,
    Cc,
    Dc,
    Ec,
    clip_out,
    clip_state,
    schedule,
    delay,
    refs,
    noise,
    p0,
    q0,
    w_idle,
    n_p,
    n_w,
    torque,
    torque_loop,
    servo_sat,
    ixc,
    record,
    traj,
    summary,
    windows,
):
    """:func:`run_batch` on one thread (small batches: no thread wake-up latency)."""
    for b in range(Etr.shape[0]):
        _run_one(
            b,
            Etr,
            par[b],
            Ac,
            Bc,
            Cc,
            Dc,
            Ec,
            clip_out,
            clip_state,
            schedule,
            delay,
            refs,
            noise,
            p0[b],
            q0[b],
            w_idle[b],
            n_p,
            n_w,
            torque,
            torque_loop,
            servo_sat,
            ixc,
            record,
            traj,
            summary,
            windows,
        )


def run_prepared(Etr, arrays, ints, sl, noise, record, traj, summary, windows):
    """Run the variants ``sl`` of prepared kernel inputs (``engine.prepare``'s arrays).

    ``Etr`` are their transitions at every level; fewer than 8 variants run on
    one thread (:func:`run_serial`: no thread wake-up latency), more in parallel.
    """
    a = arrays
    n = summary.shape[0]
    run = dispatch("run_serial", run_serial) if n < 8 else run_batch
    run(
        Etr,
        a["par"][sl],
        a["Ac"][sl],
        a["Bc"][sl],
        a["Cc"][sl],
        a["Dc"][sl],
        a["Ec"][sl],
        a["clip_out"],
        a["clip_state"],
        a["schedule"],
        ints["delay"],
        a["refs"],
        noise,
        a["p0"][sl],
        a["q0"][sl],
        a["w_idle"][sl],
        ints["n_p"],
        ints["n_w"],
        ints["torque"],
        ints["torque_loop"],
        ints["servo_sat"],
        ints["ixc"],
        record,
        traj,
        summary,
        windows,
    )
