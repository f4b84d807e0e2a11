"""Operator stress: seeded random trainee scripts in fast time, each ending in Auto position.

    python -m sim.experiments.operator_stress --scenarios calm current training --scripts 200 --seed 1 \
        --json out/operator_stress.json

A script mixes full joystick deflections on all three axes (held 1-20 s; in three scripts of ten
with the raw-moment yaw axis, which spins the vessel up to ~120°/s), mode switches at random
moments, setpoint jumps (up to 30 m and 180°), environment changes within the scenario schema's
ranges and position-reference dropouts (up to 10 s). It ends with the joystick released and
Auto position requested, then runs 120 s. Criteria (docs/experiments.md, "Operator stress"):
  - the position estimate stays within 0.5 m of the vessel at every control instant;
  - at most one estimate reset;
  - 120 s after the last Auto position request the vessel holds within 0.3 m and 5° of its
    setpoint with |r| < 1°/s (checked over the last 10 s).
A script whose environment needs, over any 10 s, more than 80 % of one axis' thrust capacity, or more
than the thrust attainable in the direction of its load (surge, sway and yaw together), is counted
apart, with the reason: the vessel is then swept away, or holds only by giving up heading, whatever the
DP system does. A sway load beside a yaw moment can lie outside the attainable set although each is
well inside its own axis' capacity.
`--only N` replays script N of each scenario and prints its timeline.

A larger vessel (k = L/1.255 m, sim.dp.sizing) gets the same scripts and criteria Froude-scaled: times and
the rate limit by √k and 1/√k, lengths by k, current speeds by √k; the wind speeds are drawn from a
full-scale range instead (a Froude-scaled basin fan would blow a gale; docs/experiments.md).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.dp.modes import MODES, DPSystem
from sim.dp.sizing import froude_ratio
from sim.simulation import Simulation

FINAL_S = 120.0
HOLD = {"position_m": 0.3, "heading_deg": 5.0, "rate_deg_s": 1.0, "window_s": 10.0}
EST_LIMIT_M = 0.5
OVERLOAD_S = 2.0       # beyond the capacity this long, on any axis: no DP system holds (counted apart)
CAPACITY_SHARE = 0.8   # of one axis' capacity (the allocator's largest force on it, with what it gives on the others)
DIRECTION_SHARE = 1.0  # of the attainable thrust in the load's direction: beyond it no DP system holds


@dataclass
class Action:
    t: float
    kind: str              # joystick | mode | setpoint | environment | dropout | restore | auto
    args: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Scale:
    """Froude scaling of the scripts and criteria to a vessel k times the model's length (k = 1: as written).
    `rate_window_s`: the rate of turn is judged on its centred mean over this window, for a plant whose own
    state carries the first-order wave motion (the 6-DOF seaway hull; the model's wave motion is kinematic,
    outside its state)."""
    k: float = 1.0
    rate_window_s: float = 0.0

    @property
    def time(self) -> float:
        return math.sqrt(self.k)

    def wind(self, wild: bool) -> float:
        """Largest wind speed drawn: the basin fan's 4 m/s on the model; at full scale a DP-operable
        20 m/s (Beaufort 8); wild: the schema's 30 m/s."""
        return 30.0 if wild else (4.0 if self.k == 1.0 else 20.0)

    def current(self, wild: bool) -> float:
        return 5.0 if wild else min(0.08 * math.sqrt(self.k), 5.0)

    @property
    def final_s(self) -> float:
        return FINAL_S * self.time

    @property
    def est_limit_m(self) -> float:
        return EST_LIMIT_M * self.k

    @property
    def hold(self) -> dict:
        return {"position_m": HOLD["position_m"] * self.k, "heading_deg": HOLD["heading_deg"],
                "rate_deg_s": HOLD["rate_deg_s"] / self.time, "window_s": HOLD["window_s"] * self.time}


RATE_WINDOW_TP = 6.0   # peak periods: a centred mean over them takes the wave-frequency yaw out of r


def vessel_scale(sim: Simulation) -> Scale:
    waves = sim.scenario.environment.waves
    window = RATE_WINDOW_TP * waves.tp if sim.seaway and waves.hs > 0.0 else 0.0
    return Scale(froude_ratio(sim.vessel), window)


def make_script(rng: np.random.Generator, scale: Scale = Scale()) -> list[Action]:
    """The random part of a script: 30-120 s of operator actions after a 2 s start (×√k at scale k).
    The random draws are the same at every scale, so script N is the same trainee on every vessel."""
    ts, lk = scale.time, scale.k
    t, end, acts = 2.0 * ts, (2.0 + rng.uniform(30.0, 120.0)) * ts, []
    dropout_until = 0.0
    if rng.random() < 0.3:
        # the raw-moment joystick: full yaw spins the vessel up to ~120°/s
        acts.append(Action(t, "gains", {"group": "joystick", "values": {"yaw_mode": "moment"}}))
    while t < end:
        k = rng.choice(["joystick", "mode", "setpoint", "environment", "dropout"], p=[0.35, 0.2, 0.15, 0.15, 0.15])
        if k == "joystick":
            hold = rng.uniform(1.0, 20.0) * ts
            acts.append(Action(t, "mode", {"mode": str(rng.choice(["joystick", "joystick_heading"]))}))
            acts.append(Action(t, "joystick", {"axes": rng.uniform(-1.0, 1.0, 3).round(3).tolist()}))
            acts.append(Action(t + hold, "joystick", {"axes": [0.0, 0.0, 0.0]}))
            t += hold
        elif k == "mode":
            acts.append(Action(t, "mode", {"mode": str(rng.choice(MODES))}))
        elif k == "setpoint":
            d, b = rng.uniform(0.0, 30.0) * lk, rng.uniform(-math.pi, math.pi)
            acts.append(Action(t, "setpoint", {"dn": d * math.cos(b), "de": d * math.sin(b),
                                               "heading_deg": float(rng.uniform(-180.0, 180.0))}))
        elif k == "environment":
            # mostly what a basin can make, sometimes anything the schema allows
            wild = rng.random() < 0.2
            env = {"current": {"speed": float(rng.uniform(0, scale.current(wild))),
                               "direction_deg": float(rng.uniform(-180, 180))},
                   "wind": {"speed": float(rng.uniform(0, scale.wind(wild))),
                            "direction_deg": float(rng.uniform(-180, 180))}}
            acts.append(Action(t, "environment", env))
        elif t >= dropout_until:
            dur = rng.uniform(0.5, 10.0) * ts
            acts.append(Action(t, "dropout", {"duration": dur}))
            acts.append(Action(t + dur, "restore"))
            dropout_until = t + dur
        t += rng.uniform(0.5, 8.0) * ts
    # the trainee takes the stick, lets go and presses Auto position (so the final setpoint is where
    # the vessel stops, not a 30 m jump still being travelled at the reference model's speed)
    t_final = max(t, dropout_until) + 0.5 * ts
    acts.append(Action(t_final, "mode", {"mode": "joystick"}))
    acts.append(Action(t_final, "joystick", {"axes": [0.0, 0.0, 0.0]}))
    acts.append(Action(t_final, "auto"))
    return sorted(acts, key=lambda a: a.t)


def script_rng(seed: int, scenario: str, index: int) -> np.random.Generator:
    key = [int(seed), sum(ord(c) * 31 ** i for i, c in enumerate(scenario)) % (2 ** 32), int(index)]
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(key)))


def _apply(sim: Simulation, dp: DPSystem, a: Action) -> None:
    if a.kind == "joystick":
        dp.set_joystick(*a.args["axes"])
    elif a.kind == "mode":
        dp.request_mode(a.args["mode"])
    elif a.kind == "setpoint":
        sp = dp.reference.setpoint
        dp.set_setpoint(sp[0] + a.args["dn"], sp[1] + a.args["de"], math.radians(a.args["heading_deg"]))
    elif a.kind == "gains":
        dp.set_gains(a.args["group"], a.args["values"])
    elif a.kind == "environment":
        sim.set_environment(a.args)
    elif a.kind == "dropout":
        sim.set_fault("position", "dropout")
    elif a.kind == "restore":
        sim.set_fault("position", "none")


def run_script(scenario: str, seed: int, index: int, trace: bool = False, final_s: float | None = None) -> dict:
    """One script; `final_s`: the time after the last Auto position request (default FINAL_S at the vessel's
    scale; a shorter one is stricter: the hold must start earlier)."""
    sim = Simulation.from_scenario(scenario, seed=seed * 1000 + index)
    sc = vessel_scale(sim)
    acts = make_script(script_rng(seed, scenario, index), sc)
    final_s = sc.final_s if final_s is None else final_s
    every_s = max(1, round(1.0 / sim.dt))
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    t_auto, worst_est, worst_t, alarms, log = None, 0.0, 0.0, set(), []
    final: list[tuple] = []
    env_sum, env_signed, env_n, worst_env = np.zeros(3), np.zeros(3), 0, None
    over_t, overload = 0.0, None
    i = 0
    t_end = math.inf
    while sim.t < t_end:
        while i < len(acts) and acts[i].t <= sim.t + 1e-9:
            a = acts[i]
            i += 1
            if a.kind == "auto":
                ok, _ = dp.request_mode("auto_position")
                t_auto, t_end = sim.t, sim.t + final_s
            else:
                _apply(sim, dp, a)
            if trace:
                log.append(f"{sim.t:7.2f} s  {a.kind} {a.args or ''}  -> mode {dp.mode}")
        if t_auto is not None and dp.mode != "auto_position" and sim.step_count % every_s == 0:
            ok, _ = dp.request_mode("auto_position")       # retried once a second while refused
            if ok:
                t_auto, t_end = sim.t, sim.t + final_s
        sim.step()
        if sim.step_count % sim.control_every:
            continue
        est = dp.estimate
        if est is not None and est.valid:
            e = math.hypot(est.eta[0] - sim.x[0], est.eta[1] - sim.x[1])
            if not math.isfinite(e) or e > worst_est:
                worst_est, worst_t = e, sim.t
        alarms.update(dp.alarms)
        signed = env_load(sim)             # body frame, like the capacity; 10 s block means
        load = np.abs(signed)
        env_sum += load
        env_signed += signed
        over_t = over_t + sim.control_period if np.any(load > dp.capacity) else 0.0
        if over_t >= OVERLOAD_S * sc.time - 1e-9 and overload is None:
            overload = (load / dp.capacity, load, sim.t)
        env_n += 1
        if env_n * sim.control_period >= 10.0 * sc.time:
            share = env_sum / env_n / dp.capacity
            mean = env_signed / env_n
            combined = direction_share(dp.allocator, -mean, dp.capacity)   # the thrust must give −load
            if worst_env is None or _over(share, combined) > _over(worst_env[0], worst_env[3]):
                worst_env = (share, mean, sim.t, combined)
            env_sum, env_signed, env_n = np.zeros(3), np.zeros(3), 0
        if t_auto is not None and dp.mode == "auto_position":
            sp = dp.reference.setpoint
            final.append((sim.t, math.hypot(sim.x[0] - sp[0], sim.x[1] - sp[1]),
                          abs(math.degrees(math.remainder(sim.x[2] - sp[2], 2 * math.pi))),
                          math.degrees(sim.x[5])))
    res = {"scenario": scenario, "index": index, "seed": seed, "actions": len(acts), "k": sc.k,
           "estimate_limit_m": sc.est_limit_m,
           "worst_estimate_m": worst_est, "worst_estimate_t": worst_t,
           "resets": int(sum(dp.observer.resets.values())) if hasattr(dp.observer, "resets") else 0,
           "alarms": sorted({re.sub(r"-?\d+(\.\d+)?", "#", a) for a in alarms})}
    res.update(_final_verdict(final, t_auto, worst_env, dp.capacity, overload, sc))
    res["pass"] = (res["recovered"] and worst_est < sc.est_limit_m and res["resets"] <= 1) and not res["exceeds"]
    res["replay"] = (f"python -m sim.experiments.operator_stress --scenarios {scenario} --seed {seed} "
                     f"--only {index}")
    if trace:
        res["trace"] = log
    return res


def env_load(sim: Simulation) -> np.ndarray:
    """Environmental force the thrusters must counter to hold still: wind and wave drift plus what the
    current does to a vessel at rest, the plant's hydrodynamic force at ν = 0 (M ν̇ with τ = 0: D_L ν_c,
    the quadratic drag when it is on, and the Munk moment of the added mass, which in a strong current
    outweighs the yaw capacity long before the drag does). On the 6-DOF seaway hull: the current through the
    damping and the waves' loads (sim/plant/seaway.py)."""
    if sim.seaway:
        return np.asarray(sim.tau_env) + sim.model.load_at_rest(sim.current.velocity_n)
    at_rest = sim.model.nu_dot(sim.x[2], 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), sim.current.velocity_n)
    return np.asarray(sim.tau_env) + sim.model.M @ np.asarray(at_rest)


def _over(share: np.ndarray, combined: float) -> float:
    """How far a 10 s block is beyond the limits (> 1: counted apart)."""
    return max(float(share.max()) / CAPACITY_SHARE, combined / DIRECTION_SHARE)


def direction_share(allocator, tau: np.ndarray, capacity: np.ndarray) -> float:
    """Share of the thrust capacity in the direction of τ that τ needs: 1/λ* for the largest λ* with λ*τ
    attainable (the allocator's answer within 0.1 % of it, each axis in units of its capacity). The
    attainable set is convex and holds 0, so λτ is attainable for every λ ≤ λ* (bisection)."""
    t = np.asarray(tau, dtype=float) / capacity
    if not np.any(t):
        return 0.0

    def attainable(lam: float) -> bool:
        got = np.asarray(allocator.allocate(lam * t * capacity).tau) / capacity
        return float(np.max(np.abs(got - lam * t))) <= 1e-3 * lam * float(np.max(np.abs(t)))

    lo, hi = 0.0, 1.0 / float(np.max(np.abs(t)))          # an axis at its capacity (often not the end)
    while attainable(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e6:
            return 0.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if attainable(mid) else (lo, mid)
    return math.inf if lo == 0.0 else 1.0 / lo


def _needed(share: np.ndarray, load: np.ndarray, capacity: np.ndarray, when: str, combined: float = 0.0) -> str:
    j = int(np.argmax(share))
    if combined / DIRECTION_SHARE > share[j] / CAPACITY_SHARE:
        return (f"environment needed {combined:.0%} of the thrust capacity in the direction of its load "
                f"(surge, sway, yaw {load[0]:+.2f}, {load[1]:+.2f}, {load[2]:+.2f}) {when}")
    return (f"environment needed {share[j]:.0%} of the {('surge', 'sway', 'yaw')[j]} capacity "
            f"({abs(load[j]):.2f} of {capacity[j]:.2f}) {when}")


def _final_verdict(final: list[tuple], t_auto, worst_env, capacity: np.ndarray, overload=None,
                   scale: Scale = Scale()) -> dict:
    out = {"t_auto": t_auto, "final_position_m": None, "final_heading_deg": None, "final_rate_deg_s": None,
           "recover_s": None, "recovered": False, "exceeds": None}
    if overload is not None:
        share, load, t = overload
        out["exceeds"] = _needed(share, load, capacity, f"for {OVERLOAD_S * scale.time:g} s up to t = {t:.1f} s")
    if worst_env is not None and (worst_env[0].max() > CAPACITY_SHARE or worst_env[3] > DIRECTION_SHARE):
        share, mean, t, combined = worst_env
        out["exceeds"] = _needed(share, mean, capacity, f"in the 10 s before t = {t:.0f} s", combined)
    if not final:
        return out
    arr = np.array(final)
    t, ep, eh, er = arr.T
    n = int(round(scale.rate_window_s / (t[1] - t[0]))) if t.size > 1 and scale.rate_window_s else 0
    if n > 1:                                  # centred mean; the ends over the samples there are
        er = np.convolve(er, np.ones(n), "same") / np.convolve(np.ones_like(er), np.ones(n), "same")
    er = np.abs(er)
    out.update(final_position_m=float(ep[-1]), final_heading_deg=float(eh[-1]), final_rate_deg_s=float(er[-1]))
    hold = scale.hold
    inside = (ep < hold["position_m"]) & (eh < hold["heading_deg"]) & (er < hold["rate_deg_s"])
    outside = np.flatnonzero(~inside)
    t_in = t[0] if outside.size == 0 else (t[outside[-1] + 1] if outside[-1] + 1 < t.size else math.inf)
    out["recover_s"] = float(t_in - t_auto) if math.isfinite(t_in) else None
    out["recovered"] = bool(math.isfinite(t_in) and t[-1] - t_in >= hold["window_s"] - 1e-6)
    return out


def _one(job):
    return run_script(*job)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["calm", "current", "training"])
    ap.add_argument("--scripts", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", type=int, default=None, help="replay one script index and print its timeline")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.only is not None:
        for scn in a.scenarios:
            r = run_script(scn, a.seed, a.only, trace=True)
            print("\n".join(r.pop("trace")))
            print(json.dumps(r, indent=1))
        return 0
    jobs = [(scn, a.seed, i) for scn in a.scenarios for i in range(a.scripts)]
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as ex:
            results = list(ex.map(_one, jobs, chunksize=4))
    else:
        results = [_one(j) for j in jobs]
    summary = summarise(results)
    print(report(summary))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"summary": summary, "scripts": results}, indent=1))
    return 0 if summary["failed"] == 0 else 1


def summarise(results: list[dict]) -> dict:
    apart = [r for r in results if r["exceeds"]]
    judged = [r for r in results if not r["exceeds"]]
    failed = [r for r in judged if not r["pass"]]
    worst = sorted(judged, key=lambda r: (r["pass"], -r["worst_estimate_m"]))[:5]
    per = {}
    for r in results:
        p = per.setdefault(r["scenario"], {"scripts": 0, "passed": 0, "apart": 0})
        p["scripts"] += 1
        p["passed"] += bool(r["pass"])
        p["apart"] += bool(r["exceeds"])
    return {"scripts": len(results), "passed": len(judged) - len(failed), "failed": len(failed),
            "apart": len(apart), "per_scenario": per,
            "worst_estimate_m": max((r["worst_estimate_m"] for r in judged), default=0.0),
            "estimate_limits_m": sorted({r["estimate_limit_m"] for r in results}),
            "max_recover_s": max((r["recover_s"] or 0.0 for r in judged), default=0.0),
            "resets": sum(r["resets"] for r in judged),
            "worst": [{k: r[k] for k in ("scenario", "index", "pass", "worst_estimate_m", "resets",
                                         "final_position_m", "final_heading_deg", "recover_s", "replay")}
                      for r in worst],
            "apart_reasons": [f"{r['scenario']} #{r['index']}: {r['exceeds']}" for r in apart]}


def report(s: dict) -> str:
    lines = [f"operator stress: {s['passed']} of {s['scripts'] - s['apart']} passed, {s['failed']} failed, "
             f"{s['apart']} counted apart (environment beyond the thrust capacity)"]
    for scn, p in s["per_scenario"].items():
        lines.append(f"  {scn:10s} {p['passed']:4d} passed of {p['scripts'] - p['apart']:4d}  ({p['apart']} apart)")
    limits = " and ".join(f"{x:.3g}" for x in s["estimate_limits_m"])
    lines.append(f"  worst estimate error {s['worst_estimate_m']:.3f} m (limit {limits} m), longest recovery "
                 f"{s['max_recover_s']:.1f} s, {s['resets']} estimate resets in all")
    lines.append("worst cases:")
    for w in s["worst"]:
        fp = "-" if w["final_position_m"] is None else f"{w['final_position_m']:.3f} m"
        fh = "-" if w["final_heading_deg"] is None else f"{w['final_heading_deg']:.2f}°"
        lines.append(f"  {'pass' if w['pass'] else 'FAIL'} {w['scenario']} #{w['index']}: "
                     f"estimate {w['worst_estimate_m']:.3f} m, final {fp} / {fh}, resets {w['resets']}, "
                     f"recovered after {w['recover_s']} s\n    {w['replay']}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
