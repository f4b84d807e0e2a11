"""The A/B twin offline: its sway step from the command line, and the comparison's export as CSV and PNG
(the console's twin view downloads the same files; docs/experiments.md, "A/B twin").

    python -m sim.experiments.twin --scenario training --seed 1 --a pinv --b rudder:32 --step 0.3 --duration 60
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.plant.actuators import NAMES
from sim.twin import J_PER_WH, MAINS, RUNS, TwinSimulation, log_columns, run_columns


# ---------------------------------------------------------------------- export
def log_table(data: np.ndarray, froude: dict, thrusters=NAMES) -> tuple[list[str], np.ndarray]:
    """Columns for the CSV export: time, both runs' pose, errors, power [W] and energy [J] per thruster (in
    the order of `thrusters`, the log's), totals [J, Wh model, Wh full scale], and the running ratio E_b/E_a
    (empty while E_a = 0)."""
    t = data[:, 0]
    names = ["t_s", "t_full_s"]
    cols = [t, t * froude["time"]]
    ratio_total = None
    totals = {}
    all_cols = log_columns(thrusters)
    for r in RUNS:
        c = {k: data[:, all_cols.index(f"{r}_{k}")] for k in run_columns(thrusters)}
        pos_err = np.hypot(c["north"] - c["sp_north"], c["east"] - c["sp_east"])
        hdg_err = np.degrees(np.arctan2(np.sin(c["heading"] - c["sp_heading"]), np.cos(c["heading"] - c["sp_heading"])))
        p_tot = sum(c[f"power_{n}"] for n in thrusters)
        e_tot = sum(c[f"energy_{n}"] for n in thrusters)
        totals[r] = e_tot
        names += [f"{r}_north_m", f"{r}_east_m", f"{r}_heading_deg", f"{r}_setpoint_north_m", f"{r}_setpoint_east_m",
                  f"{r}_setpoint_heading_deg", f"{r}_position_error_m", f"{r}_heading_error_deg",
                  *(f"{r}_power_{n}_W" for n in thrusters), f"{r}_power_total_W",
                  *(f"{r}_energy_{n}_J" for n in thrusters), f"{r}_energy_total_J",
                  f"{r}_energy_total_Wh", f"{r}_energy_total_Wh_fullscale"]
        cols += [c["north"], c["east"], np.degrees(c["heading"]),
                 c["sp_north"], c["sp_east"], np.degrees(c["sp_heading"]),
                 pos_err, hdg_err, *(c[f"power_{n}"] for n in thrusters), p_tot,
                 *(c[f"energy_{n}"] for n in thrusters), e_tot,
                 e_tot / J_PER_WH, e_tot / J_PER_WH * froude["energy"]]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio_total = np.where(totals["a"] > 0, totals["b"] / np.where(totals["a"] > 0, totals["a"], 1.0), np.nan)
    names.append("ratio_energy_total_b_over_a")
    cols.append(ratio_total)
    return names, np.column_stack(cols)


def log_csv(data: np.ndarray, froude: dict, runs: dict | None = None, thrusters=NAMES) -> str:
    """The comparison's time series as CSV text (header row, then one row per logged step)."""
    import io
    names, table = log_table(data, froude, thrusters)
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    for row in table:
        buf.write(",".join("" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")
    return buf.getvalue()


def log_plot_png(data: np.ndarray, froude: dict, runs: dict, thrusters=NAMES, mains=MAINS) -> bytes:
    """The comparison as a PNG: east position, position error, total power, the mains' and the other
    thrusters' power, energy (model and full scale) and the running energy ratio."""
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names, table = log_table(data, froude, thrusters)
    col = {n: table[:, i] for i, n in enumerate(names)}
    others = [n for n in thrusters if n not in mains]
    full = froude["scale"] == 1.0          # a full-scale vessel: m, kW and kWh; a model: mm, W and mWh
    err_k, p_k, e_k = (1.0, 1e-3, 1e-3) if full else (1e3, 1.0, 1e3)
    err_u, p_u, e_u = ("m", "kW", "kWh") if full else ("mm", "W", "mWh")
    t = col["t_s"]
    la, lb = (f"A: {runs['a']['label']}", f"B: {runs['b']['label']}") if runs else ("A", "B")
    fig, ax = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    style = {"a": dict(color="tab:blue", lw=1.2), "b": dict(color="tab:orange", lw=1.2)}
    for r, lab in (("a", la), ("b", lb)):
        ax[0, 0].plot(t, col[f"{r}_east_m"], label=lab + " east", **style[r])
        ax[0, 0].plot(t, col[f"{r}_north_m"], ls="--", label=lab + " north", **style[r])
        ax[0, 1].plot(t, col[f"{r}_position_error_m"] * err_k, label=lab, **style[r])
        ax[0, 2].plot(t, col[f"{r}_power_total_W"] * p_k, label=lab, **style[r])
        ax[1, 0].plot(t, sum(col[f"{r}_power_{n}_W"] for n in others) * p_k, label=lab + " " + "+".join(others),
                      **style[r])
        ax[1, 0].plot(t, sum(col[f"{r}_power_{n}_W"] for n in mains) * p_k, ls="--", label=lab + " mains",
                      **style[r])
        ax[1, 1].plot(t, col[f"{r}_energy_total_Wh"] * e_k, label=lab, **style[r])
    ax[1, 2].plot(t, col["ratio_energy_total_b_over_a"], "k", lw=1.2)
    ax[0, 0].set_ylabel("position [m]")
    ax[0, 1].set_ylabel(f"position error [{err_u}]")
    ax[0, 2].set_ylabel(f"shaft power, total [{p_u}]")
    ax[1, 0].set_ylabel(f"shaft power [{p_u}]")
    ax[1, 1].set_ylabel(f"energy since start [{e_u}]" + ("" if full else ", model scale"))
    if not full:
        sec = ax[1, 1].secondary_yaxis("right", functions=(lambda y: y * 1e-3 * froude["energy"] / 1e3,
                                                           lambda y: y * 1e3 / froude["energy"] * 1e3))
        sec.set_ylabel(f"full scale [kWh] (×λ⁴ = {froude['energy']:.4g})")
    ax[1, 2].set_ylabel("energy ratio E_B / E_A")
    last = col["ratio_energy_total_b_over_a"][-1] if len(t) else math.nan
    ax[1, 2].set_title(f"E_B / E_A = {last:.3f}" if math.isfinite(last) else "E_B / E_A = —", fontsize=10)
    for a in ax.ravel():
        a.grid(alpha=0.3)
    for a in ax.ravel()[:5]:
        a.legend(fontsize=7, loc="best")
    for a in ax[1]:
        a.set_xlabel("t [s]" if full else f"t [s] model scale (full scale ×√λ = {froude['time']:.3f})")
    scale = "" if full else f", λ = {froude['scale']:g}"
    fig.suptitle(f"Twin A/B comparison{scale}: {la} vs {lb}")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


# ---------------------------------------------------------------------- command line
def _run_spec(text: str) -> dict:
    """'pinv', 'rudder:32', 'qp:20' → a TwinRun dict."""
    method, _, alpha = text.partition(":")
    return {"allocation": method, **({"alpha_max_deg": float(alpha)} if alpha else {})}


def main(argv=None) -> int:
    """The A/B view's sway step offline: twin, Auto position once the observer has a fix, setpoint
    `--step` m to starboard at t = 2 s, `--duration` s; prints the energies and ratios. On a vessel k times
    Cybership II's length the defaults are Froude-scaled: 0.3 k m at 2√k s, for 60√k s (sim.dp.sizing)."""
    import argparse

    from sim.dp.sizing import froude_ratio
    ap = argparse.ArgumentParser(prog="python -m sim.experiments.twin", description=main.__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="training")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--a", default="pinv", help="run A: method[:alpha_max_deg]")
    ap.add_argument("--b", default="rudder:32", help="run B: method[:alpha_max_deg]")
    ap.add_argument("--step", type=float, default=None, help="m to starboard (default 0.3 k)")
    ap.add_argument("--duration", type=float, default=None, help="s (default 60 √k)")
    ap.add_argument("--csv", type=Path)
    ap.add_argument("--png", type=Path)
    ap.add_argument("--json", type=Path, help="write the twin's summary")
    a = ap.parse_args(argv)
    twin = TwinSimulation(a.scenario, a.seed, _run_spec(a.a), _run_spec(a.b))
    k = froude_ratio(twin.vessel)
    step = 0.30 * k if a.step is None else a.step
    duration = 60.0 * math.sqrt(k) if a.duration is None else a.duration
    t_step = 2.0 * math.sqrt(k)
    while twin.t < t_step - 1e-9:
        if twin.dp.mode != "auto_position":
            twin.dp.request_mode("auto_position")
        twin.step()
    if twin.dp.mode != "auto_position":
        raise SystemExit(f"auto_position was not accepted within {t_step:g} s (no observer fix)")
    twin.dp.set_setpoint(0.0, step, 0.0)
    twin.run(duration - twin.t)
    s = twin.twin_summary()
    others = [n for n in twin.thrusters if n not in twin.mains]
    print(f"scenario {a.scenario}, seed {a.seed}, {twin.t:g} s; sway step {step:g} m at t = {t_step:g} s")
    for r in RUNS:
        e, ef, er = s["energy_wh"][r], s["energy_wh_full"][r], s["error"][r]
        rest = sum(e[n] for n in others)
        print(f"  {r.upper()} {s['runs'][r]['label']:<28} E = {e['total']:10.4g} Wh, "
              f"{ef['total'] / 1e3:9.4g} kWh full scale (mains {e['mains']:.4g}, {'+'.join(others)} {rest:.4g} Wh); "
              f"final error {er['position']:.3g} m")
    rat = s["ratio"]
    print("  E_B/E_A: " + ", ".join(f"{k} {v:.3f}" for k, v in rat.items() if v is not None)
          + f"   (Froude: energy x{s['froude']['energy']:.4g}, power x{s['froude']['power']:.4g}, "
            f"time x{s['froude']['time']:.4g})")
    if a.json:
        import json
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"scenario": a.scenario, "seed": a.seed, "step_m": step, "t_step_s": t_step,
                                      "duration_s": duration, **s}, indent=1))
    if a.csv:
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        a.csv.write_text(log_csv(twin.log.array(max(1, int(round(0.1 / twin.dt)))), twin.froude,
                                 thrusters=twin.thrusters))
    if a.png:
        a.png.parent.mkdir(parents=True, exist_ok=True)
        a.png.write_bytes(log_plot_png(twin.log.array(5), twin.froude, twin.run_config(), twin.thrusters,
                                       twin.mains))
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
