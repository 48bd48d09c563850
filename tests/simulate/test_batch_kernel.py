"""The lanes of :mod:`compliant.simulate.batch_kernel` against the reference loop.

Reference: :func:`compliant.simulate.kernel.run_batch` (the per-variant loop that
also records trajectories) on the same batch, prepared the usual way (every
refinement level from ``augmented_transitions``). The lanes promise the same
summaries bit for bit: the same arithmetic in the same order, events redone by
the reference's own ``_advance``, refinement levels equal to
``augmented_transitions``. Every comparison is therefore exact (NaN where the
reference has NaN), stronger than the 1e-12 relative the issue asks for.
Random batches cover both interfaces, the torque loop, delays 0..3, force and
velocity limits, every architecture, sensor noise, the passivity controller,
contact onset and release, and variants that diverge.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from compliant.io.scenario import load
from compliant.models import plant
from compliant.models.batch import ParameterBatch
from compliant.models.parameters import Architecture, Scenario
from compliant.simulate import batch_kernel, engine, kernel
from compliant.simulate.results import BatchResult
from tests.conftest import EXAMPLES


def reference(pb: ParameterBatch, arch: str) -> np.ndarray:
    """Summaries from the reference loop, chunk by chunk as ``simulate_batch`` runs."""
    return _chunks(engine.prepare(pb, Architecture(arch)), pb, None)


def lanes(pb: ParameterBatch, arch: str) -> np.ndarray:
    """Summaries from the lanes (compiled even for a small batch)."""
    prep = engine.prepare(pb, Architecture(arch), lanes=True)
    pl = batch_kernel.plan(prep.arrays, prep.ints, force=True)
    assert pl.lanes
    return _chunks(prep, pb, pl)


def _chunks(prep, pb: ParameterBatch, pl: batch_kernel.Plan | None) -> np.ndarray:
    B = prep.arrays["par"].shape[0]
    out = np.zeros((B, len(kernel.SUMMARY)))
    for start in range(0, B, engine.CHUNK):
        sl = slice(start, min(B, start + engine.CHUNK))
        _, out[sl] = engine._execute(prep, sl, False, pb.scenario.simulation.seed, pl)
    return out


def assert_same(ref: np.ndarray, got: np.ndarray) -> None:
    """Bit-equal summaries (NaN where NaN); names the first differing entry."""
    same = (ref == got) | (np.isnan(ref) & np.isnan(got))
    if not same.all():
        i, j = np.argwhere(~same)[0]
        raise AssertionError(
            f"variant {i}, {kernel.SUMMARY[j]}: lanes {got[i, j]!r} != reference "
            f"{ref[i, j]!r} ({int((~same).any(axis=1).sum())} variants differ)"
        )


def environment(n: int, rng: np.random.Generator, mass: float | None) -> dict[str, np.ndarray]:
    """Uncertain surface (stiffness 1e2..1e6 N/m, damping, position) and robot mass."""
    over = {
        "environment.stiffness": 10 ** rng.uniform(2, 6, n),
        "environment.damping": rng.uniform(0, 80, n),
        "environment.position": rng.uniform(-0.01, 0.02, n),
    }
    if mass is not None:
        over["robot.mass"] = mass * rng.uniform(0.7, 1.3, n)
    return over


def unstable_gains(n: int, rng: np.random.Generator, mass: float | None) -> dict[str, np.ndarray]:
    """High target gains with delay: some variants diverge, in free space or contact."""
    return {
        "target.stiffness": 10 ** rng.uniform(2, 5.5, n),
        "target.damping": rng.uniform(10, 800, n),
        "environment.position": rng.choice([0.0, 5.0], n),
        "environment.stiffness": 10 ** rng.uniform(2, 6, n),
    }


def admittance_target(
    n: int, rng: np.random.Generator, mass: float | None
) -> dict[str, np.ndarray]:
    """Virtual mass below and above the robot's, in stiff and soft contact."""
    return {
        "environment.stiffness": 10 ** rng.uniform(3, 6, n),
        "target.mass": rng.uniform(0.5, 4.0, n),
        "target.damping": rng.uniform(5, 60, n),
    }


def stiff_contact(n: int, rng: np.random.Generator, mass: float | None) -> dict[str, np.ndarray]:
    """Stiff surfaces and little target damping: sampling feeds energy in."""
    return {
        "environment.stiffness": 10 ** rng.uniform(4, 6.5, n),
        "target.damping": rng.uniform(0.5, 10, n),
        "target.stiffness": 10 ** rng.uniform(2, 4.5, n),
    }


def bouncing(n: int, rng: np.random.Generator, mass: float | None) -> dict[str, np.ndarray]:
    """Surfaces whose contact oscillates far above the sample rate (sub-stepped)."""
    return {
        "environment.stiffness": 10 ** rng.uniform(5, 9, n),
        "environment.damping": rng.uniform(0, 40, n),
        "environment.position": rng.uniform(0.0, 0.02, n),
    }


Overrides = Callable[[int, np.random.Generator, float | None], dict[str, np.ndarray]]

# name: (example, architecture, scenario changes, random overrides); each case is a
# different generated loop (sparsity, limits, delay, modes, phases).
CASES: dict[str, tuple[str, str, dict[str, object], Overrides]] = {
    "impedance-delay1-forcelimit": (
        "lesson.toml",
        "impedance",
        {"control.delay_steps": 1, "robot.force_limit": 60.0},
        environment,
    ),
    "impedance-torqueloop-inertia-filter-noise": (
        "lesson.toml",
        "impedance",
        {
            "robot.torque_loop.bandwidth_hz": 80.0,
            "control.force_feedback": True,
            "force_sensor.cutoff_hz": 40.0,
            "force_sensor.noise_std": 0.3,
            "force_sensor.bias": 0.1,
        },
        environment,
    ),
    "impedance-delay2-diverging": (
        "lesson.toml",
        "impedance",
        {"control.delay_steps": 2},
        unstable_gains,
    ),
    "impedance-ramp-release-torqueloop-delay2": (
        "lesson.toml",
        "impedance",
        {
            "reference.trajectory": ((0.0, -0.02), (0.1, 0.04), (0.25, -0.03), (0.4, 0.03)),
            "robot.torque_loop.bandwidth_hz": 150.0,
            "control.delay_steps": 2,
        },
        environment,
    ),
    "admittance-torque-delay2-limits-tustin": (
        "lesson.toml",
        "admittance",
        {
            "control.delay_steps": 2,
            "robot.force_limit": 40.0,
            "robot.velocity_limit": 0.3,
            "control.admittance_discretization": "tustin",
            "target.mass": 6.0,
        },
        environment,
    ),
    "admittance-position-saturation-delay3-noise": (
        "lesson.toml",
        "admittance",
        {
            "robot.interface": "position",
            "robot.force_limit": 30.0,
            "robot.velocity_limit": 0.5,
            "control.delay_steps": 3,
            "force_sensor.noise_std": 0.2,
            "force_sensor.cutoff_hz": 60.0,
        },
        environment,
    ),
    "admittance-measured-velocity-limit-ramp": (
        "lesson.toml",
        "admittance",
        {
            "control.admittance_spring": "measured",
            "control.admittance_discretization": "semi-implicit-euler",
            "robot.velocity_limit": 0.04,
            "reference.trajectory": ((0.0, -0.02), (0.1, 0.04), (0.3, 0.02)),
        },
        environment,
    ),
    "admittance-position-measured-velocity-limit-tustin-delay1": (
        "lesson.toml",
        "admittance",
        {
            "robot.interface": "position",
            "control.admittance_spring": "measured",
            "control.admittance_discretization": "tustin",
            "control.delay_steps": 1,
            "robot.velocity_limit": 0.05,
            "reference.trajectory": ((0.0, 0.0), (0.2, 0.06)),
        },
        environment,
    ),
    "admittance-position-saturation-delay1": (
        "lesson.toml",
        "admittance",
        {"robot.interface": "position", "robot.force_limit": 25.0, "control.delay_steps": 1},
        environment,
    ),
    "admittance-position-measured-velocity": (
        "lesson.toml",
        "admittance",
        {
            "robot.interface": "position",
            "control.velocity_estimate": "measured",
            "robot.stiffness": 20.0,
        },
        environment,
    ),
    "hybrid-delay1-forcelimit": (
        "lesson.toml",
        "hybrid",
        {"control.hybrid_duty": 0.4, "control.delay_steps": 1, "robot.force_limit": 80.0},
        # robot.mass fixed: the hybrid's phases do not batch over it yet.
        lambda n, rng, mass: environment(n, rng, None),
    ),
    "impedance-bouncing-substeps": (
        "lesson.toml",
        "impedance",
        {"robot.mass": 0.5, "control.sample_time": 4e-3},
        bouncing,
    ),
    "admittance-position-saturation-substeps": (
        "lesson.toml",
        "admittance",
        {"robot.interface": "position", "robot.force_limit": 25.0, "robot.mass": 0.5},
        bouncing,
    ),
    "passivity-admittance": (
        "stiff_admittance_pc.toml",
        "admittance",
        {"robot.force_limit": 200.0},
        admittance_target,
    ),
    "passivity-impedance-noise": (
        "stiff_admittance_pc.toml",
        "impedance",
        {"force_sensor.noise_std": 0.5},
        stiff_contact,
    ),
}


def case_batch(name: str, n: int = 150, duration: float = 0.5) -> tuple[ParameterBatch, str]:
    example, arch, changes, overrides = CASES[name]
    sc = load(EXAMPLES / example).replace(
        **{"simulation.duration": duration, "simulation.divergence_limit": 1.0, **changes}
    )
    rng = np.random.default_rng(sum(map(ord, name)))
    return ParameterBatch(sc, overrides(n, rng, sc.robot.mass)), arch


@pytest.mark.parametrize("name", list(CASES))
def test_lanes_equal_reference(name):
    pb, arch = case_batch(name)  # 150 variants: two full blocks of lanes and a partial one
    ref = reference(pb, arch)
    assert_same(ref, lanes(pb, arch))
    assert ref[:, 9].sum() > 0  # contact switches located inside samples


@pytest.mark.parametrize(
    "name", ["impedance-bouncing-substeps", "admittance-position-saturation-substeps"]
)
def test_substepped_cases_exercise_the_substeps(name):
    pb, arch = case_batch(name)
    P = engine.prepare(pb, Architecture(arch)).arrays["par"]
    assert (P[:, kernel.P_SUBC] > 0).mean() > 0.5


def test_some_variants_diverge_and_stop_at_the_same_step():
    pb, arch = case_batch("impedance-delay2-diverging")
    ref, got = reference(pb, arch), lanes(pb, arch)
    diverged = ref[:, 0] >= 0
    assert 5 <= diverged.sum() <= 140
    np.testing.assert_array_equal(got[:, 0], ref[:, 0])
    np.testing.assert_array_equal(got[:, 1], ref[:, 1])
    assert np.all(np.isnan(got[diverged, 2]))


@pytest.mark.parametrize("name", ["passivity-admittance", "passivity-impedance-noise"])
def test_passivity_cases_exercise_the_controller(name):
    pb, arch = case_batch(name)
    off = pb.scenario.replace(**{"control.passivity_controller": False})
    changed = reference(pb, arch)[:, 4] != reference(ParameterBatch(off, pb.overrides), arch)[:, 4]
    assert changed.sum() >= 5


def test_noise_across_chunks():
    # More variants than one chunk: every chunk draws its own seeded noise.
    pb, arch = case_batch(
        "impedance-torqueloop-inertia-filter-noise", n=engine.CHUNK + 70, duration=0.06
    )
    assert_same(reference(pb, arch), lanes(pb, arch))


def test_full_levels_when_the_blas_rounds_differently():
    # coarse_transitions hands over augmented_transitions' own levels when its
    # check fails; the lanes then use those.
    pb, arch = case_batch("admittance-position-saturation-delay3-noise")
    prep = engine.prepare(pb, Architecture(arch), lanes=True)
    full = engine.prepare(pb, Architecture(arch))
    arrays = {**prep.arrays, "Etr": full.arrays["Etr"]}
    prep = engine._Prepared(
        prep.controller, prep.structure, arrays, prep.ints, prep.n, prep.sample_time
    )
    pl = batch_kernel.plan(prep.arrays, prep.ints, force=True)
    assert_same(reference(pb, arch), _chunks(prep, pb, pl))


def test_non_finite_controller_state_reruns_on_the_reference():
    # 0 * inf is NaN in the reference's dense products but absent where the lanes
    # leave a zero coefficient out: such lanes are re-run on the reference.
    pb, arch = case_batch("admittance-torque-delay2-limits-tustin", n=20)
    runs = []
    for lanes_ in (False, True):
        prep = engine.prepare(pb, Architecture(arch), lanes=lanes_)
        q0 = prep.arrays["q0"]
        q0[3, -1] = np.inf
        q0[11, 0] = np.nan
        pl = batch_kernel.plan(prep.arrays, prep.ints, force=True) if lanes_ else None
        runs.append(_chunks(prep, pb, pl))
    assert_same(*runs)
    assert runs[0][3, 0] >= 0 and runs[0][11, 0] >= 0  # both diverge (NaN state)


STRUCTURES = {
    "torque": {},
    "torque-loop": {"robot.torque_loop.bandwidth_hz": 80.0},
    "position-saturation": {"robot.interface": "position", "robot.force_limit": 30.0},
}


@pytest.mark.parametrize("name", list(STRUCTURES))
def test_levels_equal_augmented_transitions(name):
    # The premise of coarse_transitions' check (it tests a few variants only).
    sc = load(EXAMPLES / "lesson.toml").replace(**STRUCTURES[name])
    rng = np.random.default_rng(1)
    pb = ParameterBatch(sc, environment(300, rng, sc.robot.mass))
    structure, par = plant.plant_structure(sc), plant.plant_parameters(pb)
    sub = engine._substeps(structure, par, 1e-3, pb.shape)
    coarse = batch_kernel.coarse_transitions(structure, par, 1e-3, pb.shape, sub)
    ref = plant.augmented_transitions(structure, par, 1e-3, substeps=sub)
    if "Etr" in coarse:
        np.testing.assert_array_equal(coarse["Etr"], ref)
        pytest.skip("this BLAS rounds differently: the full levels are used")
    out = np.empty_like(ref)
    batch_kernel._all_levels(coarse["E0"], coarse["X"], out)
    plant.put_substep_level(out, coarse["Esub"], coarse["sub"])
    np.testing.assert_array_equal(out, ref)


def test_simulate_batch_runs_the_lanes(monkeypatch):
    monkeypatch.setattr(batch_kernel, "MIN_STEPS", 0)
    pb, arch = case_batch("impedance-delay1-forcelimit")
    got = engine.simulate_batch(pb, arch)
    ref = BatchResult.from_summary(pb, Architecture(arch), reference(pb, arch), 1e-3, got.steps)
    for field in ("stable", "diverged_at", "final_position", "final_force", "peak_force"):
        np.testing.assert_array_equal(getattr(got, field), getattr(ref, field), err_msg=field)


def test_long_delay_runs_on_the_reference():
    sc = load(EXAMPLES / "lesson.toml").replace(
        **{"control.delay_steps": batch_kernel.MAX_DELAY + 1, "simulation.duration": 0.2}
    )
    assert batch_kernel.unsupported(sc.control.delay_steps) is not None
    pb = ParameterBatch(sc, environment(10, np.random.default_rng(2), sc.robot.mass))
    got = engine.simulate_batch(pb, "impedance")
    ref = reference(pb, "impedance")
    np.testing.assert_array_equal(got.final_position, ref[:, 2])
    np.testing.assert_array_equal(got.peak_force, ref[:, 4])


def test_unbatched_scenario(lesson: Scenario):
    pb = ParameterBatch(lesson.replace(**{"simulation.duration": 0.3}))
    assert_same(reference(pb, "impedance"), lanes(pb, "impedance"))
