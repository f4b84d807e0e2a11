"""Session creation in a fresh worker-like process: the compiled kernels are loaded from the disk
cache (sim/kernels) before the worker reports ready, and a session then starts in well under 1 s.

    .venv/bin/python bench/session_start.py [--runs 3] [--scenario training]

Each run is a new Python process that (1) imports the simulation and loads every kernel, as
server/host.py does before "ready", then (2) creates a session (server/session.py: scenario, DP
system, observer matrices), steps one control period and builds a JSON frame. Prints both times.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import sim.kernels
warm = sim.kernels.warm()
t1 = time.perf_counter()
from server.session import Session
from server.host import dumps
s = Session("bench", sys.argv[1], 1)
for _ in range(s.sim.control_every):
    s.sim.step()
frame = dumps(s.sim.snapshot())
t2 = time.perf_counter()
print(json.dumps({"ready_s": t1 - t0, "warm_s": warm, "session_s": t2 - t1, "frame_bytes": len(frame)}))
"""


def measure(scenario: str = "training") -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, scenario], cwd=ROOT, capture_output=True, text=True,
                         check=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--scenario", default="training")
    a = p.parse_args(argv)
    rows = [measure(a.scenario) for _ in range(a.runs)]
    for i, r in enumerate(rows):
        print(f"run {i + 1}: worker start (imports + kernels) {r['ready_s']:.2f} s (kernels {r['warm_s']:.2f} s), "
              f"then session creation + first control period + frame {r['session_s'] * 1e3:.0f} ms")
    worst = max(r["session_s"] for r in rows)
    print(f"slowest session creation {worst * 1e3:.0f} ms (goal < 1000 ms): {'met' if worst < 1.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
