"""Station keeping of the full-scale supply vessel in a North Sea working day.

    python -m sim.experiments.station_keeping [--scenario supply-north-sea] [--minutes 30] [--seeds 1 2 3]
                                              [--workers 1] [--json out/station_keeping.json]

Each seed: the scenario (H_s 2.5 m, 12 m/s wind with gusts, 0.5 m/s current, heading into the weather), the DP
system sized to the vessel with no hand tuning (sim/dp/sizing.py), Auto position on the starting position from
the start, `--minutes` of simulated time. The first 5 minutes settle and are left out. Printed per seed: the
95th percentile of the horizontal distance to the setpoint, of the heading deviation of the low-frequency
estimate (what the DP system controls) and of the true heading (with the first-order wave yaw, which a DP
system lets be), the largest distance, and the mean shaft power. Criterion: 95th percentile position < 3 m and
heading < 2° (docs/experiments.md "Supply vessel station keeping").
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from sim.dp.modes import DPSystem
from sim.simulation import Simulation

POSITION_GOAL, HEADING_GOAL = 3.0, 2.0     # m, deg (95th percentile)
SETTLE = 300.0                             # s left out at the start


def _angle(a: float) -> float:
    return abs((a + math.pi) % (2 * math.pi) - math.pi)


def run(scenario: str = "supply-north-sea", seed: int = 1, minutes: float = 30.0) -> dict:
    sim = Simulation.from_scenario(scenario, seed=seed, control={"mode": "auto_position"})
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    pos, lf, true, power = [], [], [], []
    every = int(round(1.0 / sim.dt))                   # one sample a second
    for k in range(int(round(minutes * 60.0 / sim.dt))):
        sim.step()
        if k % every == 0 and sim.t >= SETTLE:
            sp = dp.reference.setpoint
            pos.append(math.hypot(sim.x[0] - sp[0], sim.x[1] - sp[1]))
            lf.append(math.degrees(_angle(float(dp.estimate.eta[2]) - sp[2])))
            true.append(math.degrees(_angle(sim.x[2] - sp[2])))
            power.append(sum(sim.power))
    return {"scenario": scenario, "seed": seed, "minutes": minutes, "mode": dp.mode,
            "p95_position_m": float(np.percentile(pos, 95)), "max_position_m": float(np.max(pos)),
            "p95_heading_lf_deg": float(np.percentile(lf, 95)), "p95_heading_true_deg": float(np.percentile(true, 95)),
            "mean_power_kw": float(np.mean(power)) / 1e3, "alarms": list(dp.alarms)}


def _job(args) -> dict:
    return run(*args)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="supply-north-sea")
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    jobs = [(a.scenario, s, a.minutes) for s in a.seeds]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        rows = list(pool.map(_job, jobs))
    ok = True
    for r in rows:
        good = r["p95_position_m"] < POSITION_GOAL and r["p95_heading_lf_deg"] < HEADING_GOAL
        ok &= good
        print(f"{r['scenario']} seed {r['seed']}, {r['minutes']:g} min: p95 position {r['p95_position_m']:.2f} m "
              f"(max {r['max_position_m']:.2f}), p95 heading {r['p95_heading_lf_deg']:.2f}° low-frequency / "
              f"{r['p95_heading_true_deg']:.2f}° with the wave yaw, mean power {r['mean_power_kw']:.0f} kW "
              f"[{'PASS' if good else 'FAIL'}]")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(rows, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
