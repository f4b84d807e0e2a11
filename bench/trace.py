"""Closed-loop reference traces of the Ch. 6 and Ch. 7 runs, to check that a rewrite of the numeric
core leaves the numbers where they were (tests/test_trace.py compares to 1e-9).

    .venv/bin/python bench/trace.py --out tests/data/trace_reference.npz    # record
    .venv/bin/python bench/trace.py --compare tests/data/trace_reference.npz

Ch. 6: "thesis-ch6", High acceleration feedback, Observer B with the IMU, seed 1, 60 s, and the PID
preset, seed 2, 30 s. Ch. 7: "thesis-ch7-sway-step", rudder-assisted allocation α_max = 32°, seed 1,
40 s with the actuator lag on. "training" (wind, current, waves, anemometer), Auto position, 30 s.
Every control instant records the true state, the actuators, the observer state, the commanded τ
and the energy.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np

from sim.dp.modes import DPSystem
from sim.simulation import Simulation

CASES = {
    "ch6_high": ("thesis-ch6", 1, 60.0, {"control": {"controller_preset": "high", "mode": "auto_position"}}),
    "ch6_pid": ("thesis-ch6", 2, 30.0, {"control": {"controller_preset": "pid", "mode": "auto_position"}}),
    "ch7_rudder32": ("thesis-ch7-sway-step", 1, 40.0,
                     {"control": {"alpha_max_deg": 32.0, "allocation": "rudder"},
                      "simulation": {"ideal_actuators": False}}),
    "training": ("training", 3, 30.0, {"control": {"mode": "auto_position"}}),
}


def record(name: str, seconds: float | None = None) -> np.ndarray:
    scenario, seed, duration, over = CASES[name]
    sim = Simulation.from_scenario(scenario, seed=seed, **over)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    n_ctl = int(round((seconds or duration) / sim.control_period))
    rows = []
    for _ in range(n_ctl):
        for _ in range(sim.control_every):
            sim.step()
        a = sim.actuators.state
        rows.append(np.concatenate([[sim.t], sim.eta, sim.nu, np.asarray(sim.nu_dot, float), a.omega, a.delta,
                                    np.asarray(sim.tau_thr, float), np.asarray(sim.tau_env, float),
                                    np.asarray(dp.tau_cmd, float), dp.observer.x, sim.energy]))
    return np.array(rows)


def record_all(seconds: float | None = None) -> dict[str, np.ndarray]:
    return {name: record(name, seconds) for name in CASES}


def compare(ref: dict, new: dict) -> dict[str, float]:
    """Largest |new − ref| / (1 + |ref|) per case over its whole trace."""
    out = {}
    for name, a in ref.items():
        b = new[name][: len(a)]
        out[name] = float(np.max(np.abs(b - a) / (1.0 + np.abs(a))))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path)
    p.add_argument("--compare", type=Path)
    a = p.parse_args(argv)
    traces = record_all()
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(a.out, **traces)
        print(f"wrote {a.out}: " + ", ".join(f"{k} {v.shape}" for k, v in traces.items()))
    if a.compare:
        ref = dict(np.load(a.compare))
        for name, err in compare(ref, traces).items():
            print(f"{name:14s} max relative difference {err:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
