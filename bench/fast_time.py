"""Fast time: simulated seconds per wall second on one core, one run and a batch, DP system on.

    .venv/bin/python bench/fast_time.py [--seconds 60] [--batch 64] [--batch-seconds 10] [--replay]

One run: "thesis-ch6" in Auto position with Observer B, the High preset, stepped by
`Simulation.run`. Batch: `sim.batch.BatchSimulation` of `--batch` seeds of the same scenario; the
figure is the total simulated time of all runs per wall second. Both also per CPU second of this
process (what the machine's other load does not change much). `--replay` also times the Ch. 6
nine-run replay `python -m sim.experiments.accel_feedback` (3 seeds × 3 presets × 1800 s) as a
subprocess, JSON and plot to a temporary directory (goal < 15 s).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.batch import BatchSimulation
from sim.dp.modes import DPSystem
from sim.simulation import Simulation

OVER = {"control": {"mode": "auto_position", "controller_preset": "high"}}


def timed(fn) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def single(seconds: float) -> dict:
    sim = Simulation.from_scenario("thesis-ch6", seed=1, **OVER)
    sim.gnc = DPSystem(sim.vessel, sim.scenario)
    sim.run(2.0)
    wall, cpu = timed(lambda: sim.run(seconds))
    return {"sim_s": seconds, "wall_s": wall, "cpu_s": cpu, "x_wall": seconds / wall, "x_cpu": seconds / cpu}


def batch(n: int, seconds: float) -> dict:
    b = BatchSimulation("thesis-ch6", list(range(1, n + 1)), overrides=OVER)
    b.run(1.0)
    wall, cpu = timed(lambda: b.run(seconds))
    total = n * seconds
    return {"runs": n, "sim_s": total, "wall_s": wall, "cpu_s": cpu, "x_wall": total / wall, "x_cpu": total / cpu}


def replay() -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "sim.experiments.accel_feedback", "--json", f"{tmp}/r.json",
                        "--plot", f"{tmp}/r.png"], cwd=ROOT, check=True, capture_output=True)
        return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--batch-seconds", type=float, default=10.0)
    p.add_argument("--replay", action="store_true")
    a = p.parse_args(argv)
    s = single(a.seconds)
    print(f"one run, DP on: {s['sim_s']:.0f} s simulated in {s['wall_s']:.2f} s wall ({s['x_wall']:.0f}x real time; "
          f"{s['x_cpu']:.0f}x per CPU second)   goal >= 2000x")
    b = batch(a.batch, a.batch_seconds)
    print(f"batch of {b['runs']}, DP on: {b['sim_s']:.0f} s simulated in {b['wall_s']:.2f} s wall "
          f"({b['x_wall']:.0f}x real time in total; {b['x_cpu']:.0f}x per CPU second)   goal >= 10000x")
    if a.replay:
        r = replay()
        print(f"Ch. 6 nine-run replay (python -m sim.experiments.accel_feedback): {r:.1f} s   goal < 15 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
