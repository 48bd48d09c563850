"""One ``stable`` verdict per run: a variant of a batch gets its single run's verdict.

The verdict is a function of the run's own summary and its own noise level
(:func:`compliant.simulate.results.verdict`), so a batch that mixes noisy and
noise-free variants, or variants with other force scales, judges each one as
:func:`compliant.simulate.engine.simulate` judges it alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from compliant.io.scenario import load
from compliant.models.batch import ParameterBatch
from compliant.simulate.engine import simulate, simulate_batch
from tests.conftest import EXAMPLES, vary


@pytest.fixture
def bouncing():
    """The stiff admittance without its passivity controller: a bouncing limit cycle."""
    sc = load(EXAMPLES / "stiff_admittance_pc.toml")
    return vary(sc, control__passivity_controller=False, simulation__duration=2.0)


def test_every_variant_equals_its_single_run(bouncing):
    noise = np.array([0.0, 1e-9, 0.0, 1e-3])
    gain = np.array([200.0, 200.0, 20.0, 20.0])
    pb = ParameterBatch(bouncing, {"force_sensor.noise_std": noise, "target.stiffness": gain})
    batch = simulate_batch(pb, "admittance")
    singles = [
        simulate(vary(bouncing, force_sensor__noise_std=n, target__stiffness=k), "admittance")
        for n, k in zip(noise, gain, strict=True)
    ]
    for i, one in enumerate(singles):
        assert bool(batch.stable[i]) == one.stable, i
        assert np.isnan(batch.diverged_at[i]) == (one.diverged_at is None)
        if noise[i] == 0:  # the same run (noise streams differ between batch and single)
            assert batch.peak_force[i] == pytest.approx(one.peak_force, rel=1e-8)
    # The noise-free limit cycle is not stable, in the batch as alone.
    assert not singles[0].stable and not batch.stable[0]
