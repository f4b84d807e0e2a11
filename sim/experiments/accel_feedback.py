"""Chapter 6 replay: PID vs Low/High acceleration feedback in the basin sea state (Lindegaard 2003, Sec. 6.3;
criteria in docs/experiments.md).

    python -m sim.experiments.accel_feedback [--duration S] [--seeds 1 2 3] [--analyse-from S]
                                             --json out.json --plot out.png

For every seed the three presets run on the same wave realisation ("thesis-ch6": JONSWAP head seas
H_s = 2 cm, T_p = 0.75 s, γ = 3.3), with Observer B and the IMU in the loop, 30 min each; the
window from `--analyse-from` (default 600 s) to the end is analysed. Also prints Table 6.2 (the
frequency-response criterion) and the drift-rejection criterion per seed.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from sim.analysis.loops import freq_response, h_2, h_inf, surge_loop
from sim.config import load_vessel
from sim.dp.control import preset, synthesise
from sim.dp.modes import DPSystem
from sim.plant.vessel import vessel_matrices
from sim.simulation import Simulation

PRESETS = ("pid", "low", "high")
# Table 6.3 (normalised to PID) and Table 6.2
THESIS_63 = {"pid": dict(s_x=1.0, x_rms=1.0, s_tau1=1.0, tau1_rms=1.0, tau1_mean=1.0),
             "low": dict(s_x=0.86, x_rms=0.86, s_tau1=0.96, tau1_rms=0.96, tau1_mean=1.04),
             "high": dict(s_x=0.83, x_rms=0.82, s_tau1=0.99, tau1_rms=0.99, tau1_mean=1.02)}
THESIS_62 = {"pid": (1.0, 1.0, 1.0, 1.0), "low": (0.56, 0.95, 0.56, 1.30), "high": (0.34, 0.92, 0.33, 1.65)}
COLUMNS = ("s_x", "x_rms", "s_tau1", "tau1_rms", "tau1_mean")


class IdealStates:
    """State feedback on the true LF states ('ideal state feedback' of docs/experiments.md), same
    controller and allocation; the reference for what the observer costs."""

    def __init__(self, sim: Simulation, preset_name: str):
        from sim.dp.allocation import make_allocator
        from sim.dp.control import Controller
        from sim.dp.modes import axis_capacity
        M, D = vessel_matrices(sim.vessel)
        ctl = sim.scenario.control
        self.sim = sim
        self.allocator = make_allocator(ctl.allocation, sim.vessel, ctl.alpha_max_deg)
        self.controller = Controller(M, D, preset(preset_name), axis_capacity(self.allocator), sim.control_period)
        self.tau_cmd = np.zeros(3)
        self.estimate = None

    def update(self, meas, dt):
        s, z = self.sim, np.zeros(3)
        tau = self.controller.compute(s.eta, s.nu, np.array(s.nu_dot), z, z, z)
        cmd = self.allocator.allocate(tau)
        self.controller.advance(cmd.tau)
        self.tau_cmd = tau
        self.estimate = type("E", (), {"eta": s.eta})()
        return cmd

    def snapshot(self) -> dict:
        return {}


def run_one(preset_name: str, seed: int, duration: float, analyse_from: float,
            scenario: str = "thesis-ch6", ideal: bool = False, overrides: dict | None = None) -> dict:
    """One basin run; statistics over t ≥ analyse_from. x is the LF North position (the vessel's
    own motion, what DP controls); x_total adds the WF motion (what the camera sees)."""
    over = {"control": {"controller_preset": preset_name, "mode": "auto_position"}, **(overrides or {})}
    sim = Simulation.from_scenario(scenario, seed=seed, **over)
    dp = IdealStates(sim, preset_name) if ideal else DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    n_ctl = int(round(duration / sim.control_period))
    rows = []
    for _k in range(n_ctl):
        for _ in range(sim.control_every):
            sim.step()
        t = sim.t
        if t >= analyse_from - 1e-9:
            est = dp.estimate
            rows.append((t, *sim.eta, *sim.eta_wf, *dp.tau_cmd, *est.eta, sim.waves.drift))
    a = np.array(rows)
    x, y = a[:, 1], a[:, 2]
    x_tot, y_tot = x + a[:, 4], y + a[:, 5]
    tau1 = a[:, 7]
    return {
        "preset": preset_name, "seed": seed, "duration": duration, "analyse_from": analyse_from,
        "s_x": float(np.std(x)), "s_y": float(np.std(y)), "x_rms": float(np.sqrt(np.mean(x ** 2))),
        "s_tau1": float(np.std(tau1)), "tau1_rms": float(np.sqrt(np.mean(tau1 ** 2))),
        "tau1_mean": float(np.mean(tau1)),
        "s_x_total": float(np.std(x_tot)), "s_y_total": float(np.std(y_tot)),
        "s_tau2": float(np.std(a[:, 8])), "tau2_rms": float(np.sqrt(np.mean(a[:, 8] ** 2))),
        "x_mean": float(np.mean(x)), "drift_mean": float(np.mean(a[:, -1])),
        "series": {"t": a[::25, 0].tolist(), "x": x[::25].tolist(), "x_hat": a[::25, 10].tolist(),
                   "tau1": tau1[::25].tolist()},
    }


def table_62(t_f: float = 0.5) -> dict:
    """Table 6.2, the frequency-response criterion: normalised induced gains from surge disturbance
    (state feedback), plus the ratio |h_xw|_AFB / |h_xw|_PID at 0.1 rad/s and at 10⁻⁴ rad/s."""
    M, D = vessel_matrices(load_vessel("cybership2"))
    out, base, base_w = {}, None, None
    w = np.array([1e-4, 0.01, 0.1, 1.0])
    for name in PRESETS:
        g = preset(name).model_copy(update={"t_f": t_f})
        A, B, Cx, Ct = surge_loop(synthesise(g, M, D), M[0, 0], D[0, 0])
        v = np.array([h_inf(A, B, Cx), h_inf(A, B, Ct), h_2(A, B, Cx), h_2(A, B, Ct)])
        hw = np.abs(freq_response(A, B, Cx, w))
        if base is None:
            base, base_w = v, hw
        out[name] = {"hinf_x": v[0] / base[0], "hinf_tau": v[1] / base[1], "h2_x": v[2] / base[2],
                     "h2_tau": v[3] / base[3], "ratio_w1e-4": float(hw[0] / base_w[0]),
                     "ratio_w0.1": float(hw[2] / base_w[2]), "abs": v.tolist()}
    return out


def summarise(runs: list[dict]) -> dict:
    """Per seed ratios to PID, then mean over seeds."""
    seeds = sorted({r["seed"] for r in runs})
    ratios = {p: {c: [] for c in (*COLUMNS, "s_y")} for p in PRESETS}
    for s in seeds:
        by = {r["preset"]: r for r in runs if r["seed"] == s}
        if "pid" not in by:
            continue
        for p in PRESETS:
            if p in by:
                for c in (*COLUMNS, "s_y"):
                    ratios[p][c].append(by[p][c] / by["pid"][c] if by["pid"][c] != 0 else float("nan"))
    mean = {p: {c: float(np.mean(v)) if v else float("nan") for c, v in cols.items()} for p, cols in ratios.items()}
    return {"per_seed": ratios, "mean": mean}


def drift_rejection_checks(runs: list[dict]) -> dict:
    """The drift-rejection criterion (Table 6.3, docs/experiments.md) per seed."""
    out = {}
    for s in sorted({r["seed"] for r in runs}):
        by = {r["preset"]: r for r in runs if r["seed"] == s}
        if not all(p in by for p in PRESETS):
            continue
        sx = {p: by[p]["s_x"] for p in PRESETS}
        hi = sx["high"] / sx["pid"]
        t_rms = [by[p]["tau1_rms"] / by["pid"]["tau1_rms"] for p in ("low", "high")]
        s_y = [by[p]["s_y"] / by["pid"]["s_y"] for p in ("low", "high")]
        out[str(s)] = {"order": bool(sx["high"] <= sx["low"] < sx["pid"]), "s_x_high_ratio": hi,
                       "s_x_high_in_range": bool(0.30 <= hi <= 0.90),
                       "tau1_rms_ratios": t_rms, "tau1_rms_in_range": bool(all(0.90 <= v <= 1.10 for v in t_rms)),
                       "s_y_ratios": s_y, "s_y_in_range": bool(all(0.9 <= v <= 1.1 for v in s_y))}
    return out


def print_report(runs, summary, t62, checks, file=None) -> None:
    def p(*a):
        print(*a, file=file or sys.stdout)
    p("Table 6.3 (normalised to PID; simulated mean over seeds | thesis)")
    p(f"{'':6s}" + "".join(f"{c:>18s}" for c in COLUMNS))
    for name in PRESETS:
        m = summary["mean"][name]
        p(f"{name:6s}" + "".join(f"{m[c]:9.3f} | {THESIS_63[name][c]:5.2f}  " for c in COLUMNS))
    p("\nAbsolute values per run")
    p(f"{'preset':6s} {'seed':>4s} {'s_x[mm]':>8s} {'s_y[mm]':>8s} {'x_rms[mm]':>9s} {'s_xtot[mm]':>10s} "
      f"{'s_tau1[N]':>9s} {'tau1_rms':>8s} {'tau1_mean':>9s}")
    for r in runs:
        p(f"{r['preset']:6s} {r['seed']:4d} {1e3*r['s_x']:8.3f} {1e3*r['s_y']:8.3f} {1e3*r['x_rms']:9.3f} "
          f"{1e3*r['s_x_total']:10.3f} {r['s_tau1']:9.4f} {r['tau1_rms']:8.4f} {r['tau1_mean']:9.4f}")
    p("\nTable 6.2 / frequency-response criterion (state feedback, surge, T_f = 0.5 s; simulated | thesis)")
    p(f"{'':6s}{'Hinf x':>16s}{'Hinf tau':>16s}{'H2 x':>16s}{'H2 tau':>16s}{'|h|@0.1':>9s}{'|h|@1e-4':>9s}")
    for name in PRESETS:
        t = t62[name]
        th = THESIS_62[name]
        keys = ("hinf_x", "hinf_tau", "h2_x", "h2_tau")
        p(f"{name:6s}" + "".join(f"{t[k]:8.3f} | {v:4.2f} " for k, v in zip(keys, th))
          + f"{t['ratio_w0.1']:9.4f}{t['ratio_w1e-4']:9.4f}")
    p("\nDrift-rejection criterion per seed")
    for s, c in checks.items():
        p(f"seed {s}: order {c['order']}, s_x High/PID {c['s_x_high_ratio']:.3f} in [0.30, 0.90]: "
          f"{c['s_x_high_in_range']}, tau1_rms ratios {np.round(c['tau1_rms_ratios'], 3).tolist()} in range: "
          f"{c['tau1_rms_in_range']}, s_y ratios {np.round(c['s_y_ratios'], 3).tolist()}: {c['s_y_in_range']}")


def plot(runs, summary, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    colours = {"pid": "C0", "low": "C1", "high": "C2"}
    seed0 = runs[0]["seed"]
    for r in runs:
        if r["seed"] == seed0:
            s = r["series"]
            ax[0].plot(np.array(s["t"]), 1e3 * np.array(s["x"]), colours[r["preset"]], lw=0.7, label=r["preset"])
    ax[0].set(xlabel="t [s]", ylabel="LF North x [mm]", title=f"North position, seed {seed0}")
    ax[0].legend()
    cols = ("s_x", "x_rms", "s_tau1", "tau1_rms")
    xs = np.arange(len(cols))
    for i, name in enumerate(PRESETS):
        m = summary["mean"][name]
        ax[1].bar(xs + 0.27 * (i - 1), [m[c] for c in cols], 0.25, color=colours[name], label=f"{name} (sim)")
        ax[1].plot(xs + 0.27 * (i - 1), [THESIS_63[name][c] for c in cols], "k_", ms=14)
    ax[1].set_xticks(xs, cols)
    ax[1].set(title="Table 6.3, normalised (bars: sim, dashes: thesis)", ylim=(0, 1.3))
    ax[1].legend(fontsize=8)
    M, D = vessel_matrices(load_vessel("cybership2"))
    w = np.logspace(-4, 1, 400)
    for name in PRESETS:
        A, B, Cx, _ = surge_loop(synthesise(preset(name), M, D), M[0, 0], D[0, 0])
        ax[2].semilogx(w, 20 * np.log10(np.abs(freq_response(A, B, Cx, w))), colours[name], label=name)
    ax[2].set(xlabel="ω [rad/s]", ylabel="|h_xw1| [dB re 1 m/N]", title="Fig. 6.1: surge disturbance → x")
    ax[2].legend()
    ax[2].grid(True, which="both", lw=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(duration: float = 1800.0, seeds=(1, 2, 3), analyse_from: float | None = None,
        scenario: str = "thesis-ch6", ideal: bool = False, position_noise: float | None = None) -> dict:
    if analyse_from is None:
        analyse_from = duration / 3.0          # 30 min runs, last 20 min analysed
    over = {"sensors": {"position": {"noise": position_noise}}} if position_noise is not None else None
    runs = [run_one(p, s, duration, analyse_from, scenario, overrides=over) for s in seeds for p in PRESETS]
    summary = summarise(runs)
    res = {"runs": runs, "summary": summary, "table_6_2": table_62(),
           "drift_rejection": drift_rejection_checks(runs),
           "thesis_table_6_3": THESIS_63, "thesis_table_6_2": THESIS_62, "position_noise": position_noise}
    if ideal:
        iruns = [run_one(p, s, duration, analyse_from, scenario, ideal=True) for s in seeds for p in PRESETS]
        res["ideal_runs"] = iruns
        res["ideal_summary"] = summarise(iruns)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=1800.0, help="length of each run [s] (default 1800)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="wave seeds (default 1 2 3)")
    ap.add_argument("--analyse-from", type=float, default=None, help="start of the analysed window [s] "
                    "(default duration/3: the last 20 of 30 min)")
    ap.add_argument("--ideal", action="store_true", help="also run ideal state feedback (true LF states)")
    ap.add_argument("--position-noise", type=float, default=None, help="override the camera noise std [m]")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--plot", type=Path, default=None, help="write a PNG plot here")
    args = ap.parse_args(argv)
    t0 = time.time()
    res = run(args.duration, tuple(args.seeds), args.analyse_from, ideal=args.ideal,
              position_noise=args.position_noise)
    print_report(res["runs"], res["summary"], res["table_6_2"], res["drift_rejection"])
    if args.ideal:
        print("\nIdeal state feedback (true LF states, same controller and allocation), mean ratios to PID")
        for name in PRESETS:
            m = res["ideal_summary"]["mean"][name]
            print(f"{name:6s} s_x {m['s_x']:.3f}  x_rms {m['x_rms']:.3f}  s_tau1 {m['s_tau1']:.3f}  "
                  f"tau1_rms {m['tau1_rms']:.3f}  tau1_mean {m['tau1_mean']:.3f}")
    print(f"\n{len(res['runs'])} runs of {args.duration:g} s in {time.time() - t0:.1f} s wall time")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        slim = {**res, "runs": [{k: v for k, v in r.items() if k != "series"} for r in res["runs"]]}
        if "ideal_runs" in res:
            slim["ideal_runs"] = [{k: v for k, v in r.items() if k != "series"} for r in res["ideal_runs"]]
        args.json.write_text(json.dumps(slim, indent=2))
    if args.plot:
        plot(res["runs"], res["summary"], args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
