"""Cost of one allocation call: pseudo-inverse vs rudder-assisted vs constrained QP (DAQP).

    .venv/bin/python bench/allocation.py [--calls 4000] [--repeats 7]

All three methods get the same τ sequence (seeded): the Ch. 7 sway-step demand decaying to zero,
plus random demands inside the attainable set, so both "rudder needed" and "rudder idle" paths
run. Each repeat times every method once, interleaved; medians are reported. Two figures per
method: the whole `allocate(tau)` (force allocation + inverse map + command τ), which is what the
loop pays, and the force-allocation stage alone. Goals (docs/benchmarks.md): rudder ≤ 0.5× QP and ≤ 10× pinv.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.config import load_vessel  # noqa: E402
from sim.dp.allocation import METHODS, make_allocator  # noqa: E402
from sim.dp.allocation.base import check_tau, configuration_matrix  # noqa: E402


def tau_sequence(vessel, calls: int, seed: int = 1) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    b0 = configuration_matrix(vessel)[:, [0, 2, 4]]
    half = calls // 2
    decay = np.exp(-np.linspace(0, 6, half))[:, None] * np.array([0.0, 0.24, 0.0])
    decay += rng.normal(0, 1e-4, decay.shape)                 # noise on τ_c, as from the observer
    rand = rng.uniform([-1.5, -1.5, -0.3], [1.5, 1.5, 0.3], (calls - half, 3)) @ b0.T
    seq = np.vstack([decay, rand])
    return [t for t in seq[rng.permutation(len(seq))]]


def time_calls(fn, taus) -> float:
    t0 = time.perf_counter()
    for t in taus:
        fn(t)
    return (time.perf_counter() - t0) / len(taus)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    vessel = load_vessel("cybership2")
    allocs = {m: make_allocator(m, vessel, alpha_max_deg=32.0) for m in METHODS}
    taus = tau_sequence(vessel, args.calls)
    full = {m: [] for m in METHODS}
    stage = {m: [] for m in METHODS}
    for a in allocs.values():                                 # warm-up
        time_calls(a.allocate, taus[:200])
    for _ in range(args.repeats):
        for m, a in allocs.items():
            full[m].append(time_calls(a.allocate, taus))
            stage[m].append(time_calls(lambda t, a=a: a.allocate_forces(check_tau(t)), taus))
    f = {m: statistics.median(v) * 1e6 for m, v in full.items()}
    s = {m: statistics.median(v) * 1e6 for m, v in stage.items()}
    print(f"{args.calls} τ per repeat, {args.repeats} repeats, median µs per call")
    print(f"{'method':8s} {'allocate(tau)':>14s} {'force stage':>12s}")
    for m in METHODS:
        print(f"{m:8s} {f[m]:14.1f} {s[m]:12.1f}")
    r_qp, r_pinv = f["rudder"] / f["qp"], f["rudder"] / f["pinv"]
    print(f"rudder/qp:   {r_qp:.2f}  (force stage {s['rudder'] / s['qp']:.2f})   goal <= 0.50")
    print(f"rudder/pinv: {r_pinv:.2f}  (force stage {s['rudder'] / s['pinv']:.2f})   goal <= 10")
    ok = r_qp <= 0.5 and r_pinv <= 10.0
    print("goals met" if ok else "GOAL MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
