"""Cost of the 6-DOF unified plant (fluid memory on) against the existing 3-DOF vessel step.

    .venv/bin/python bench/unified.py [--vessel supply] [--dt 0.05] [--steps 4000] [--repeats 5]

Prints simulated seconds per wall second for the 6-DOF plant alone and with JONSWAP wave forces
(60 components, drift on), and the cost ratio of one 6-DOF step to one 3-DOF `VesselModel.step`
(sim/plant/vessel.py, the Cybership II model) measured in the same run. Minimum over repeats (shared machine).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.config import load_vessel  # noqa: E402
from sim.hydro.data import HydroData  # noqa: E402
from sim.plant.environment.wave_loads import WaveLoads  # noqa: E402
from sim.plant.unified import UnifiedPlant  # noqa: E402
from sim.plant.vessel import VesselModel  # noqa: E402


def six_dof(data, steps, dt, waves):
    p = UnifiedPlant.from_hydro(data)
    sea = WaveLoads.jonswap_sea(data, 5.0, 0.56, math.pi / 2, np.random.default_rng(1)) if waves else None
    tau, zero = np.zeros(6), np.zeros(6)
    t0 = time.perf_counter()
    for _ in range(steps):
        p.step(tau, sea.tau(p.t, p.eta[5]) if waves else zero, dt)
    return (time.perf_counter() - t0) / steps, p.n_mem


def three_dof(steps, dt):
    m = VesselModel(load_vessel(ROOT / "config" / "vessels" / "cybership2.toml"))
    x, tau, vc = (0.0, 0.0, 0.0, 0.1, 0.0, 0.0), (1.0, 0.5, 0.1), (0.0, 0.0)
    t0 = time.perf_counter()
    for _ in range(steps):
        x, _ = m.step(x, tau, vc, dt)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vessel", default="supply")
    ap.add_argument("--dt", type=float, default=0.05)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    data = HydroData.load(ROOT / "config" / "vessels" / f"{a.vessel}-hydro.npz")
    p6, p6w, p3 = [], [], []
    n = 0
    for _ in range(a.repeats):
        s, n = six_dof(data, a.steps, a.dt, False)
        p6.append(s)
        p6w.append(six_dof(data, a.steps, a.dt, True)[0])
        p3.append(three_dof(a.steps, a.dt))
    s6, s6w, s3 = min(p6), min(p6w), min(p3)
    print(f"vessel {a.vessel}, dt = {a.dt} s, {n} fluid-memory states, RK4")
    print(f"6-DOF plant step:               {s6 * 1e6:7.1f} us  -> {a.dt / s6:7.0f} x real time")
    print(f"6-DOF plant + wave forces step: {s6w * 1e6:7.1f} us  -> {a.dt / s6w:7.0f} x real time")
    print(f"3-DOF VesselModel.step:         {s3 * 1e6:7.1f} us  (ratio 6-DOF/3-DOF {s6 / s3:.1f})")


if __name__ == "__main__":
    main()
