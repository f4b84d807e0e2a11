"""The thesis' Ch. 7 experiment: power saved by using the rudders in a 0.30 m sway step.

    python -m sim.experiments.rudder_step --alpha-max 0 10 20 32 --json out.json --plot out.png

Closed loop per α_max (Lindegaard 2003, Sec. 7.4.2; docs/experiments.md): scenario
`thesis-ch7-sway-step` (calm water, setpoint steps from [0, 0, 0] to [0, 0.30, 0] at t = 2 s, no
reference filter), DPSystem with the "ch7" controller preset (K_i = 0, K_p = diag(0.5, 0.8, 0.5),
K_d = diag(8, 6, 1), (7.52)-(7.54)) and the position/heading-only observer on the simulated (noisy)
position and heading sensors, and the rudder-assisted allocation with inward sectors and r° = 1.5 mN.
The scenario's actuators are ideal (no shaft lag, no rudder rate; the thesis' models have none,
Sec. 7.1); `--lag` turns the lag on.

Power is normalised as the thesis does (Sec. 7.4.2; docs/theory/allocation.md §6): P̄ = (|ω|/ω_ref)³
with ω_ref = ω_max, energy its time integral; only ratios against the α_max = 0 run are compared
with the thesis.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.dp.allocation.power import normalised_power, omega_ref, power_summary
from sim.plant.actuators import NAMES
from sim.simulation import Simulation

SCENARIO = "thesis-ch7-sway-step"
THESIS = {"peak_main_32": 0.15, "peak_bow_32": 0.50}          # Sec. 7.4.3, the only printed figures
# The reference simulation of docs/theory/allocation.md §7 (true states, RK4, dt = 0.05 s):
# α: (peak main, sum, E_main, peak bow, E_bow)
REF_SIM = {
    10: (0.328, 0.321, 0.325, 0.649, 0.658),
    20: (0.193, 0.179, 0.184, 0.551, 0.562),
    32: (0.153, 0.127, 0.131, 0.496, 0.509),
}
RATIO_KEYS = ("peak_main", "peak_main_sum", "energy_main", "peak_bow", "energy_bow")


@dataclass
class Run:
    alpha_max_deg: float
    t: np.ndarray          # (k,) s, every physics step
    eta: np.ndarray        # (k, 3) true position and heading
    eta_d: np.ndarray      # (k, 3) setpoint
    omega: np.ndarray      # (k, 3) actual shaft speeds [rev/s]
    delta: np.ndarray      # (k, 2) actual rudder angles [rad]
    delta_cmd: np.ndarray  # (k, 2) commanded rudder angles [rad]
    tau_cmd: np.ndarray    # (k, 3) τ_c sent to the allocation


def run(alpha_max_deg: float, seed: int = 1, duration: float = 60.0, noise: bool = True,
        lag: bool = False, alloc: dict | None = None, progress=None) -> Run:
    """One closed-loop run; `alloc` are allocation parameters (e.g. {"r0_x": 0.0}); `progress(fraction)`,
    if given, is called every 250 steps (it only observes: the numbers do not depend on it)."""
    from sim.dp.modes import DPSystem
    over = {"control": {"alpha_max_deg": float(alpha_max_deg), "allocation": "rudder"},
            "simulation": {"duration": duration, "ideal_actuators": not lag}}
    if not noise:
        over["sensors"] = {"position": {"noise": 0.0}, "heading": {"noise_deg": 0.0}}
    sim = Simulation.from_scenario(SCENARIO, seed=seed, **over)
    dp = DPSystem(sim.vessel, sim.scenario)
    if alloc:
        dp.set_gains("allocation", dict(alloc))
    assert dp.allocator.method == "rudder" and dp.allocator.params.alpha_max_deg == alpha_max_deg
    sim.gnc = dp
    n = int(round(duration / sim.dt))
    t = np.empty(n + 1)
    eta, eta_d, omega = np.empty((n + 1, 3)), np.zeros((n + 1, 3)), np.empty((n + 1, 3))
    delta, delta_cmd, tau = np.empty((n + 1, 2)), np.empty((n + 1, 2)), np.zeros((n + 1, 3))
    setpoint = np.zeros(3)
    events = sorted((e.t, e.value) for e in sim.scenario.events if e.type == "setpoint")
    for k in range(n + 1):
        if k:
            sim.step()
        if progress is not None and k % 250 == 0:
            progress(k / n if n else 1.0)
        st = sim.actuators.state
        t[k], eta[k], omega[k], delta[k], delta_cmd[k] = sim.t, sim.eta, st.omega, st.delta, st.delta_cmd
        tau[k] = dp.tau_cmd
        for te, v in events:            # the setpoint the loop is holding at this instant
            if te <= sim.t + 1e-9:
                setpoint = np.array([v.get("north", 0.0), v.get("east", 0.0), math.radians(v.get("heading_deg", 0.0))])
        eta_d[k] = setpoint
    return Run(float(alpha_max_deg), t, eta, eta_d, omega, delta, delta_cmd, tau)


def rudder_activity(r: Run) -> dict:
    """Chatter measures (Sec. 7.4.3): zero/non-zero switches of the rudder commands over the run, and in
    the second half (vessel near its setpoint, τ_c mostly noise) the largest change of a rudder
    command between control instants and the time share with |δ| > 20°."""
    on = np.abs(r.delta_cmd) > 0.0
    late = r.t >= r.t[-1] / 2
    d = np.degrees(r.delta_cmd[late])
    steps = np.abs(np.diff(d, axis=0)).max() if len(d) > 1 else 0.0
    return {"switches": int(np.sum(on[1:] != on[:-1])),
            "late_max_step_deg": float(steps),
            "late_share_above_20deg": float((np.abs(d).max(axis=1) > 20.0).mean()) if len(d) else 0.0}


def summarise(r: Run, ref: np.ndarray) -> dict:
    s = power_summary(r.t, r.omega, ref)
    err = r.eta[-1] - r.eta_d[-1]
    at = {f"{tt:g}": float(np.interp(tt, r.t, r.eta[:, 1])) for tt in (10.0, 20.0, 40.0, r.t[-1])}
    return {"alpha_max_deg": r.alpha_max_deg, **s,
            "peak_omega": {n: float(np.abs(r.omega[:, i]).max()) for i, n in enumerate(NAMES)},
            "delta_range_deg": {"port": [float(np.degrees(r.delta[:, 0].min())),
                                         float(np.degrees(r.delta[:, 0].max()))],
                                "starboard": [float(np.degrees(r.delta[:, 1].min())),
                                              float(np.degrees(r.delta[:, 1].max()))]},
            "final_position_error": float(math.hypot(err[0], err[1])),
            "final_heading_error_deg": float(np.degrees(math.atan2(math.sin(err[2]), math.cos(err[2])))),
            "y_at": at, "tau_y_peak": float(r.tau_cmd[:, 1].max()),
            "rudder_activity": rudder_activity(r)}


def ratios(s: dict, s0: dict) -> dict:
    main = lambda d: max(d["port"], d["starboard"])                    # noqa: E731
    return {"peak_main": main(s["peak_power"]) / main(s0["peak_power"]),
            "peak_main_sum": s["peak_power"]["mains"] / s0["peak_power"]["mains"],
            "energy_main": s["energy"]["mains"] / s0["energy"]["mains"],
            "peak_bow": s["peak_power"]["bow"] / s0["peak_power"]["bow"],
            "energy_bow": s["energy"]["bow"] / s0["energy"]["bow"]}


def acceptance(runs: list[Run], summaries: list[dict], rat: dict) -> list[tuple[str, str, bool]]:
    """The acceptance criteria (Ch. 7) of docs/experiments.md; only those the α set allows."""
    out = []
    alphas = [s["alpha_max_deg"] for s in summaries]
    if 32.0 in rat:
        r = rat[32.0]
        out += [("peak main ratio at 32° in [0.11, 0.19]", f"{r['peak_main']:.3f}", 0.11 <= r["peak_main"] <= 0.19),
                ("peak bow ratio at 32° in [0.40, 0.60]", f"{r['peak_bow']:.3f}", 0.40 <= r["peak_bow"] <= 0.60),
                ("main energy ratio at 32° < 0.25", f"{r['energy_main']:.3f}", r["energy_main"] < 0.25),
                ("bow energy ratio at 32° < 0.65", f"{r['energy_bow']:.3f}", r["energy_bow"] < 0.65)]
    if len(rat) >= 2:
        seq = [(a, rat[a]) for a in sorted(rat)]
        falls = all(seq[i + 1][1][k] < seq[i][1][k] for i in range(len(seq) - 1) for k in RATIO_KEYS)
        out.append(("every ratio falls as α_max grows", ", ".join(f"{a:g}°" for a, _ in seq), falls))
    if 0.0 in alphas and len(runs) > 1:
        base = runs[alphas.index(0.0)]
        diff = max(float(np.abs(r.eta[:, :2] - base.eta[:, :2]).max()) for r in runs)
        out.append(("tracking differs by < 5 mm", f"{diff * 1e3:.3f} mm", diff < 5e-3))
    port_ok = all(float(r.delta[:, 0].max()) <= 0.0 and float(r.delta_cmd[:, 0].max()) <= 0.0 for r in runs)
    stbd_ok = all(float(r.delta[:, 1].min()) >= 0.0 and float(r.delta_cmd[:, 1].min()) >= 0.0 for r in runs)
    out.append(("port rudder ≤ 0, starboard ≥ 0 throughout", "", port_ok and stbd_ok))
    return out


def table(summaries: list[dict], rat: dict) -> str:
    lines = ["ratios to α_max = 0 (ours | reference simulation, true states)",
             f"{'α_max':>6} {'peak main':>15} {'peak main sum':>15} {'E main':>15} {'peak bow':>15} {'E bow':>15}"]
    for s in summaries:
        a = s["alpha_max_deg"]
        if a not in rat:
            continue
        ref = REF_SIM.get(int(a)) if float(a).is_integer() else None
        cells = [f"{rat[a][k]:.3f} | {ref[i]:.3f}" if ref else f"{rat[a][k]:.3f} |   -  "
                 for i, k in enumerate(RATIO_KEYS)]
        lines.append(f"{a:6g} " + " ".join(f"{c:>15}" for c in cells))
    lines.append(f"thesis (Sec. 7.4.3): at 32° main-propeller peak power {THESIS['peak_main_32']:.0%} of α_max = 0, "
                 f"bow-thruster peak about {THESIS['peak_bow_32']:.0%}; no other numbers printed")
    return "\n".join(lines)


STYLES = {0.0: "--", 10.0: "-.", 20.0: ":", 32.0: "-"}   # as in Figs. 7.11-7.16


def plot(runs: list[Run], ref: np.ndarray, path: str | Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    base = next((r for r in runs if r.alpha_max_deg == 0.0), None)
    # Normalise so the α_max = 0 peak is 1, as the thesis' figures (Sec. 7.4.2); ratios are unchanged.
    norm = (np.abs(base.omega).max(axis=0) if base is not None else ref)
    b = normalised_power((base if base is not None else runs[0]).omega, norm)
    main_peak = float((b[:, 0] + b[:, 1]).max())
    fig, ax = plt.subplots(3, 2, figsize=(11, 10), sharex=True)
    for r in runs:
        ls = STYLES.get(r.alpha_max_deg, "-")
        lab = f"α_max = {r.alpha_max_deg:g}°"
        p = normalised_power(r.omega, norm)
        p[:, :2] /= main_peak                                  # so the mains' sum peaks at 1 at α_max = 0
        e = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(r.t)[:, None], axis=0)])
        ax[0, 0].plot(r.t, r.omega[:, 0], "tab:red", ls=ls, lw=1)
        ax[0, 0].plot(r.t, r.omega[:, 1], "tab:green", ls=ls, lw=1, label=lab)
        ax[0, 1].plot(r.t, np.degrees(r.delta[:, 0]), "tab:red", ls=ls, lw=1)
        ax[0, 1].plot(r.t, np.degrees(r.delta[:, 1]), "tab:green", ls=ls, lw=1, label=lab)
        ax[1, 0].plot(r.t, p[:, 0] + p[:, 1], "k", ls=ls, lw=1, label=lab)
        ax[1, 1].plot(r.t, e[:, 0] + e[:, 1], "k", ls=ls, lw=1, label=lab)
        ax[2, 0].plot(r.t, p[:, 2], "tab:blue", ls=ls, lw=1, label=lab)
        ax[2, 1].plot(r.t, e[:, 2], "tab:blue", ls=ls, lw=1, label=lab)
    ax[0, 0].set_ylabel("shaft speed ω [rev/s]\n(red port, green starboard)")
    ax[0, 1].set_ylabel("rudder angle δ [deg]\n(red port, green starboard)")
    ax[1, 0].set_ylabel("main propellers P̄₁ + P̄₂ (normalised)")
    ax[1, 1].set_ylabel("main propellers energy ∫P̄ dt [s]")
    ax[2, 0].set_ylabel("bow thruster P̄₃")
    ax[2, 1].set_ylabel("bow thruster energy ∫P̄ dt [s]")
    for a in ax.ravel():
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    for a in ax[2]:
        a.set_xlabel("t [s]")
    fig.suptitle("Rudder-assisted allocation, 0.30 m sway step at t = 2 s (cf. thesis Figs. 7.11-7.16)\n"
                 "power normalised so that the α_max = 0 run peaks at 1 (mains: their sum)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def experiment(alphas, seed=1, duration=60.0, noise=True, lag=False, alloc=None,
               progress=None) -> tuple[list[Run], dict]:
    """All runs, their summaries, ratios to α_max = 0 and the acceptance checks (the CLI's JSON).
    `progress(fraction)` over the whole experiment, if given (the browser's thesis-run button)."""
    alphas = list(alphas)
    runs = []
    for i, a in enumerate(alphas):
        step = None if progress is None else (lambda f, i=i: progress((i + f) / len(alphas)))
        runs.append(run(a, seed, duration, noise, lag, alloc, progress=step))
    from sim.config import load_vessel
    ref = omega_ref(load_vessel("cybership2"))
    summaries = [summarise(r, ref) for r in runs]
    s0 = next((s for s in summaries if s["alpha_max_deg"] == 0.0), None)
    rat = {s["alpha_max_deg"]: ratios(s, s0) for s in summaries if s0 is not None and s is not s0}
    checks = acceptance(runs, summaries, rat)
    result = {
        "setup": {"scenario": SCENARIO, "seed": seed, "duration_s": duration,
                  "states": "observer (position/heading only) on noisy sensors" if noise
                  else "observer (position/heading only) on noise-free sensors",
                  "actuators": "shaft lag and rudder rate limit" if lag else "ideal (no lag, no rate limit)",
                  "allocation": {"method": "rudder", **(alloc or {})},
                  "omega_ref_rev_s": {n: float(v) for n, v in zip(NAMES, ref)}},
        "runs": summaries,
        "ratios_to_alpha0": {f"{a:g}": v for a, v in rat.items()},
        "acceptance": [{"check": c, "value": v, "pass": ok} for c, v, ok in checks],
        "thesis": THESIS,
    }
    return runs, result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Thesis Ch. 7 rudder-assisted allocation experiment")
    ap.add_argument("--alpha-max", type=float, nargs="+", default=[0.0, 10.0, 20.0, 32.0], metavar="DEG")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=60.0, help="s")
    ap.add_argument("--no-noise", action="store_true", help="noise-free position and heading sensors")
    ap.add_argument("--lag", action="store_true", help="shaft lag and rudder rate limit (non-ideal actuators)")
    ap.add_argument("--r0", type=float, default=None, help="anti-chatter translation r°_x [N] (default config)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    a = ap.parse_args(argv)
    alloc = {"r0_x": a.r0} if a.r0 is not None else None
    runs, result = experiment(a.alpha_max, a.seed, a.duration, not a.no_noise, a.lag, alloc)
    print(f"scenario {SCENARIO}, seed {a.seed}, {a.duration:g} s; states: {result['setup']['states']}; "
          f"actuators: {result['setup']['actuators']}")
    print(f"{'α_max':>6} {'peak P̄ port':>12} {'stbd':>8} {'bow':>8} {'E port':>8} {'E stbd':>8} {'E bow':>8} "
          f"{'max|δ| [°]':>10} {'y(10 s)':>8} {'y(end)':>8} {'final err':>10} {'late Δδ':>8}")
    for s in result["runs"]:
        pk, en = s["peak_power"], s["energy"]
        dmax = max(-s["delta_range_deg"]["port"][0], s["delta_range_deg"]["starboard"][1]) + 0.0
        print(f"{s['alpha_max_deg']:6g} {pk['port']:12.5f} {pk['starboard']:8.5f} {pk['bow']:8.5f} "
              f"{en['port']:8.4f} {en['starboard']:8.4f} {en['bow']:8.4f} {dmax:10.2f} "
              f"{s['y_at']['10']:8.4f} {list(s['y_at'].values())[-1]:8.4f} {s['final_position_error']:10.4f} "
              f"{s['rudder_activity']['late_max_step_deg']:8.2f}")
    if result["ratios_to_alpha0"]:
        print(table(result["runs"], {float(k): v for k, v in result["ratios_to_alpha0"].items()}))
    ok = True
    for c in result["acceptance"]:
        print(f"  [{'pass' if c['pass'] else 'FAIL'}] {c['check']}" + (f": {c['value']}" if c["value"] else ""))
        ok &= c["pass"]
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=2))
    if a.plot:
        plot(runs, np.array(list(result["setup"]["omega_ref_rev_s"].values())), a.plot)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
