"""Call every kernel once with the argument types the simulation uses, so the compiled code is
loaded from the on-disk cache (or compiled, the first time) before a user needs it."""
from __future__ import annotations

import numpy as np


def run() -> None:
    from sim.config import catalog
    from sim.dp.allocation.inverse import ActuatorModel, closed_form, inverse_main
    from sim.dp.modes import DPSystem
    from sim.simulation import Simulation
    scenarios = catalog().scenarios
    scen = scenarios.get("training") or next(iter(scenarios.values()))
    for allocation in ("rudder", "pinv"):
        sim = Simulation.from_scenario(scen, seed=0, control={"mode": "auto_position", "allocation": allocation})
        sim.gnc = DPSystem(sim.vessel, sim.scenario)
        for _ in range(3 * sim.control_every):
            sim.step()
        sim.snapshot()
    dp = sim.gnc
    dp.allocator.allocate(np.array([1.0, 0.5, 0.1]))
    m = ActuatorModel.of(sim.vessel)
    inverse_main(m, 1.0, 0.5)
    closed_form(m, 1.0, 0.5)
    sim.model.rhs(sim.x, np.zeros(3), np.zeros(2))
    sim.model.step(sim.x, np.zeros(3), np.zeros(2), sim.dt)
    sim.model.coriolis_force(0.1, 0.0, 0.1, 0.1, 0.0)
    sim.model.nu_dot(0.0, 0.1, 0.0, 0.0, np.zeros(3), np.zeros(2))
    from sim.dp.allocation import make_allocator
    make_allocator("rudder", sim.vessel).candidates[0][1].allocate(np.array([1.0, 0.5, 0.1]))
