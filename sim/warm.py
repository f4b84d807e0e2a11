"""Compile the plant's numba kernels into their on-disk cache, so no user waits for a compile.

    python -m sim.warm

`make install` runs it once; later processes (the server's workers among them) load the compiled code.
"""
from __future__ import annotations

import time


def warm() -> float:
    """Run each kernel once on the shipped vessels; returns the seconds it took."""
    t0 = time.perf_counter()
    from sim.config import load_vessel
    from sim.plant.actuators import ActuatorDynamics
    from sim.plant.seaway import hydro_data
    from sim.plant.unified import UnifiedPlant
    for name in ("cybership2", "supply"):
        dyn = ActuatorDynamics(load_vessel(name), dt=0.02)
        dyn.step()
    plant = UnifiedPlant.from_hydro(hydro_data(load_vessel("supply")))
    plant.step([0.0] * 6, [0.0] * 6, 0.05)
    plant.rhs(plant.x, plant.c0)
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"plant kernels compiled and cached in {warm():.1f} s")
