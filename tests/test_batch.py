"""BatchSimulation: every run of a batch equals the same scenario and seed run alone, bit for bit."""
import numpy as np
import pytest

from sim.batch import BatchSimulation
from sim.dp.modes import DPSystem
from sim.simulation import Simulation

OVER = {"control": {"mode": "auto_position"}}


def single(scenario, seed, seconds):
    sim = Simulation.from_scenario(scenario, seed=seed, **OVER)
    sim.gnc = DPSystem(sim.vessel, sim.scenario)
    sim.run(seconds)
    return sim


def test_batch_runs_equal_single_runs_bit_for_bit():
    scen = ["training", "thesis-ch6", "training"]
    seeds = [1, 2, 3]
    batch = BatchSimulation(scen, seeds, overrides=OVER)
    ticks = []
    batch.run(6.0, block=50, callback=lambda b: ticks.append(b.t))
    assert len(ticks) == 6 and ticks[-1] == pytest.approx(6.0)
    for i, (s, k) in enumerate(zip(scen, seeds)):
        one = single(s, k, 6.0)
        b = batch.sims[i]
        assert np.array_equal(b.x, one.x) and np.array_equal(b.gnc.observer.x, one.gnc.observer.x)
        assert np.array_equal(b.gnc.tau_cmd, one.gnc.tau_cmd) and np.array_equal(b.energy, one.energy)
        assert b.snapshot() == one.snapshot()
    # the runs differ from each other (the comparison is not between copies of one run)
    assert not np.array_equal(batch.x[0], batch.x[2])


def test_batch_checks_its_arguments():
    with pytest.raises(ValueError, match="2 scenarios for 3 seeds"):
        BatchSimulation(["calm", "calm"], [1, 2, 3])
    b = BatchSimulation("calm", [1, 2], dp=False)
    assert len(b) == 2 and b.x.shape == (2, 6)
