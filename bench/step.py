"""Cost of one physics step against one step of the peer simulator's supply-vessel DP loop.

    .venv/bin/python bench/step.py [--steps 4000] [--repeats 7]

Ours: vessel (RK4) + actuators + environment (current, wind, 100-component JONSWAP waves with WF
motion and drift) + sensors (position, heading, IMU), scenario thesis-ch6 with the actuators
running. Peer: PythonVehicleSimulator `supply('DPcontrol')`: DP PID + pseudo-inverse allocation +
Euler dynamics + 6-DOF kinematics, h = 0.02 s. Both measured interleaved in one run; the ratio uses
the minimum over repeats of each (least disturbed by other load), the medians are printed beside it.
The peer is found through PEER_SIM_SRC (bench/peer.py); without it only ours is measured.
Goals: physics step ≤ 0.1× the peer's DP step, the closed loop (DP system on, Auto position) per
physics step ≤ 0.3×.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import peer  # noqa: E402

from sim.simulation import Simulation  # noqa: E402


def ours(steps: int) -> float:
    sim = Simulation.from_scenario("thesis-ch6", seed=1)
    sim.set_actuators([10.0, 9.0, 20.0], [0.1, -0.05])
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    return (time.perf_counter() - t0) / steps


def ours_with_gnc(steps: int) -> float | None:
    try:
        from sim.dp.modes import DPSystem
    except ImportError:
        return None
    sim = Simulation.from_scenario("thesis-ch6", seed=1, control={"mode": "auto_position"})
    sim.gnc = DPSystem(sim.vessel, sim.scenario)
    sim.run(1.0)                # past the observer's start-up
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    return (time.perf_counter() - t0) / steps


def theirs(steps: int, supply, attitude_euler) -> float:
    v = supply("DPcontrol", 4.0, 4.0, 50.0, 0.5, -20.0)
    eta, nu, u = np.zeros(6), v.nu.copy(), v.u_actual.copy()
    h = 0.02
    t0 = time.perf_counter()
    for _ in range(steps):
        u_control = v.DPcontrol(eta, nu, h)
        nu, u = v.dynamics(eta, nu, u, u_control, h)
        eta = attitude_euler(eta, nu, h)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    try:
        supply, attitude_euler, origin = peer.load()
    except peer.PeerMissing as e:
        print(f"peer skipped: {e}")
        print(f"ours, physics step (vessel+actuators+environment+sensors): "
              f"{min(ours(args.steps) for _ in range(args.repeats)) * 1e6:8.1f} us")
        return
    a, b, c = [], [], []
    for _ in range(args.repeats):
        a.append(ours(args.steps))
        b.append(theirs(args.steps, supply, attitude_euler))
        g = ours_with_gnc(args.steps // 4)
        if g is not None:
            c.append(g)
    # The minimum over repeats is the least-disturbed measurement of each (the machine is shared);
    # the medians are printed too.
    ma, mb = min(a), min(b)
    da, db = statistics.median(a), statistics.median(b)
    print(f"peer: PythonVehicleSimulator supply DP loop ({origin})")
    print(f"ours, physics step (vessel+actuators+environment+sensors): {ma * 1e6:8.1f} us")
    print(f"peer, supply DP loop step:                                 {mb * 1e6:8.1f} us")
    print(f"ratio ours/peer: {ma / mb:.2f}  (goal <= 0.10; was <= 0.50)   "
          f"[medians: {da * 1e6:.1f} / {db * 1e6:.1f} us = {da / db:.2f}]")
    if c:
        mc = min(c)
        print(f"ours incl. DP system (observer+controller+allocation at 25 Hz, Auto position): {mc * 1e6:8.1f} "
              f"us/step, ratio {mc / mb:.2f}  (goal <= 0.30)")


if __name__ == "__main__":
    main()
