"""Wind squall with and without wind feedforward, on the same seed.

    python -m sim.experiments.wind_feedforward [--seed 1] [--json out/wind_feedforward.json]

Scenario `training` (light current, waves, a 2 m/s breeze with gusts), Auto position. After 60 s a squall
arrives from the beam: the mean wind ramps to `--squall` m/s (default 3.5: 0.6 N, 40 % of the sway capacity
at model scale and within the integrator's 50 % limit, so both runs can hold) over `--rise` s (default 3)
and stays. Both runs draw the same random streams; they
differ only in `wind_feedforward`. Printed: the peak position deviation after the squall with and
without, and their ratio (criterion: below 0.7, docs/experiments.md "Wind feedforward").
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from sim.dp.modes import DPSystem
from sim.simulation import Simulation

GOAL = 0.7


def run(feedforward: bool, seed: int = 1, squall: float = 3.5, rise: float = 3.0, t_squall: float = 60.0,
        after: float = 90.0, direction_deg: float = 90.0) -> dict:
    sim = Simulation.from_scenario("training", seed=seed)
    dp = DPSystem(sim.vessel, sim.scenario)
    dp.set_gains("controller", {"wind_feedforward": feedforward})
    sim.gnc = dp
    sim.set_environment({"wind": {"direction_deg": direction_deg}})
    dp.request_mode("joystick")
    sim.run(2.0)
    ok, why = dp.request_mode("auto_position")
    assert ok, why
    base = sim.environment.wind.speed
    dev, t = [], []
    while sim.t < t_squall + after:
        if t_squall <= sim.t <= t_squall + rise + sim.control_period:
            f = min(1.0, (sim.t - t_squall) / rise)
            sim.set_environment({"wind": {"speed": base + f * (squall - base)}})
        for _ in range(sim.control_every):
            sim.step()
        sp = dp.reference.setpoint
        t.append(sim.t)
        dev.append(math.hypot(sim.x[0] - sp[0], sim.x[1] - sp[1]))
    t, dev = np.array(t), np.array(dev)
    before = dev[(t > t_squall - 30) & (t < t_squall)]
    post = dev[t >= t_squall]
    return {"feedforward": feedforward, "peak_after_m": float(post.max()), "peak_before_m": float(before.max()),
            "t_peak_s": float(t[t >= t_squall][post.argmax()] - t_squall),
            "final_m": float(dev[-1])}


def experiment(seed: int = 1, **kw) -> dict:
    off, on = run(False, seed, **kw), run(True, seed, **kw)
    ratio = on["peak_after_m"] / off["peak_after_m"]
    return {"seed": seed, "without": off, "with": on, "ratio": ratio, "goal": GOAL, "pass": ratio < GOAL}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--squall", type=float, default=3.5, help="wind speed after the squall [m/s]")
    ap.add_argument("--rise", type=float, default=3.0, help="squall rise time [s]")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    r = experiment(a.seed, squall=a.squall, rise=a.rise)
    for k in ("without", "with"):
        x = r[k]
        print(f"{k:8s} feedforward: peak deviation {x['peak_after_m'] * 1000:7.1f} mm after the squall "
              f"(at +{x['t_peak_s']:.1f} s; {x['peak_before_m'] * 1000:.1f} mm before), "
              f"final {x['final_m'] * 1000:.1f} mm")
    print(f"ratio with/without {r['ratio']:.3f}  (goal < {GOAL}): {'pass' if r['pass'] else 'FAIL'}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(r, indent=1))
    return 0 if r["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
