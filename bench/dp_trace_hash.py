"""Hashes of closed-loop runs with the DP system: the guard that a speed-up changed no result, bit for bit.

    .venv/bin/python bench/dp_trace_hash.py [--seconds 60] [--check FILE] [--write FILE]

Per case (seed 1, DPSystem attached, a second of joystick, then Auto position; the driven cases then change
mode, stick and thruster faults): every physics step the hash takes the plant state `sim.x` (its bytes), every
control period the DP snapshot's estimate and `tau_cmd`, and the whole snapshot as JSON (alarms, references,
thrusters). Floats enter through repr, which is exact.
Print the table, write it (--write) or compare with a table written before (--check: exit 1 on any difference).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.dp.modes import DPSystem  # noqa: E402
from sim.simulation import Simulation  # noqa: E402

SCENARIOS = ("training", "calm", "current", "redundant", "thesis-ch6")


def _joystick(sim, dp, t):
    """Back to joystick with a changing stick, joystick-heading, then Auto position with nudges (the joystick
    moves the setpoint)."""
    if t < 1e-9:
        dp.request_mode("joystick")
    if t < 20.0:
        dp.set_joystick(0.3, -0.2, 0.1 if t < 10.0 else -0.15)
    elif t < 21.0:
        dp.set_joystick(0.0, 0.0, 0.0)
        dp.request_mode("joystick_heading")
    elif t < 30.0:
        dp.set_joystick(-0.2, 0.1, 0.2)
    elif t < 40.0:
        dp.set_joystick(0.0, 0.0, 0.0)
        dp.request_mode("auto_position")
    else:
        dp.set_joystick(0.1, 0.05, -0.05)


def _trip(sim, dp, t):
    """The bow thruster trips at 20 s and is reset at 40 s; the port shaft loses half its thrust at 30 s."""
    if abs(t - 20.0) < 1e-9:
        sim.set_fault("bow", "trip")
    elif abs(t - 30.0) < 1e-9:
        sim.set_fault("port", "loss", 0.5)
    elif abs(t - 40.0) < 1e-9:
        sim.set_fault("bow", "none")


CASES = {**{name: (name, None) for name in SCENARIOS},
         "training+joystick": ("training", _joystick), "training+trip": ("training", _trip),
         "supply-training+joystick": ("supply-training", _joystick)}   # 5 thrusters, an azimuth turning


def run(case: str, seconds: float) -> str:
    scenario, driver = CASES[case]
    sim = Simulation.from_scenario(scenario, seed=1)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    h = hashlib.sha256()
    dp.request_mode("joystick")
    sim.run(1.0)
    dp.request_mode("auto_position")
    n = int(round(seconds / sim.dt))
    k_ctl = 0
    for _ in range(n):
        control = sim.step_count % sim.control_every == 0
        if control and driver is not None:
            driver(sim, dp, k_ctl * sim.control_period)     # time since Auto position was requested
        sim.step()
        h.update(np.asarray(sim.x, dtype=float).tobytes())     # the plant state (a tuple of floats)
        if control:
            k_ctl += 1
            snap = dp.snapshot()
            h.update(repr((snap["estimate"], snap["tau_cmd"])).encode())
            h.update(json.dumps(snap, sort_keys=True, default=repr).encode())
    return h.hexdigest()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--check", help="a table written by --write: exit 1 on a difference")
    ap.add_argument("--write", help="write the table to this file")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    a = ap.parse_args(argv)
    table = {case: run(case, a.seconds) for case in a.cases}
    bad = 0
    ref = json.loads(Path(a.check).read_text()) if a.check else {}
    for case, digest in table.items():
        flag = ""
        if a.check:
            flag = "  same" if ref.get(case) == digest else "  DIFFERENT"
            bad += ref.get(case) != digest
        print(f"{case:20s} {digest}{flag}")
    if a.write:
        Path(a.write).write_text(json.dumps(table, indent=1) + "\n")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
