"""Many independent runs stepped together: `BatchSimulation(scenarios, seeds)`.

    batch = BatchSimulation(["thesis-ch6"] * 3, seeds=[1, 2, 3],
                            overrides={"control": {"mode": "auto_position"}})
    batch.run(600.0)
    batch.x              # (n_runs, 6) states; batch.sims[i] is run i

Each run is a `Simulation` with its own DP system, random streams and state, so a run in a batch
equals the same scenario and seed run alone, bit for bit (tests/test_batch.py). The runs are
stepped run by run in blocks of `block` physics steps: they share nothing, so the order across runs
cannot change a number, and each run's steps go through the compiled kernels (sim/kernels) without
touching the others' state. DP-capability sweeps build on this: one scenario, many seeds or
environments, the statistics over the run axis.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim.config import Scenario
from sim.simulation import Simulation


class BatchSimulation:
    def __init__(self, scenarios: str | Path | Scenario | Sequence, seeds: Sequence[int], dp: bool = True,
                 overrides: dict | None = None):
        seeds = [int(s) for s in seeds]
        if isinstance(scenarios, str | Path | Scenario):
            scenarios = [scenarios] * len(seeds)
        if len(scenarios) != len(seeds):
            raise ValueError(f"batch: {len(scenarios)} scenarios for {len(seeds)} seeds (need one per seed, or one)")
        self.sims: list[Simulation] = []
        for scen, seed in zip(scenarios, seeds):
            sim = Simulation.from_scenario(scen, seed=seed, **(overrides or {}))
            if dp:
                from sim.dp.modes import DPSystem
                sim.gnc = DPSystem(sim.vessel, sim.scenario)
            self.sims.append(sim)
        dts = {s.dt for s in self.sims}
        if len(dts) != 1:
            raise ValueError(f"batch: the runs must share one physics step dt, got {sorted(dts)}")
        self.dt = dts.pop()

    def __len__(self) -> int:
        return len(self.sims)

    @property
    def t(self) -> float:
        return self.sims[0].t if self.sims else 0.0

    @property
    def x(self) -> np.ndarray:
        """(n_runs, 6): N, E, ψ, u, v, r of every run."""
        return np.array([s.x for s in self.sims])

    def step(self, n: int = 1) -> None:
        """n physics steps of every run."""
        for sim in self.sims:
            step = sim.step
            for _ in range(n):
                step()

    def run(self, seconds: float, block: int | None = None, callback=None) -> BatchSimulation:
        """Advance every run by `seconds`. With `callback(batch)`, it is called every `block` steps
        (all runs at the same time then)."""
        n = int(round(seconds / self.dt))
        if callback is None or not block:
            self.step(n)
            return self
        done = 0
        while done < n:
            k = min(block, n - done)
            self.step(k)
            done += k
            callback(self)
        return self

    def snapshots(self) -> list[dict[str, Any]]:
        return [s.snapshot() for s in self.sims]
