"""The A/B twin offline: its sway step from the command line, and the comparison's export as CSV and PNG
(the console's twin view downloads the same files; docs/experiments.md, "A/B twin").

    python -m sim.experiments.twin --scenario training --seed 1 --a pinv --b rudder:32 --step 0.3 --duration 60
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.twin import J_PER_WH, LOG_COLS, LOG_RUN_COLS, RUNS, TwinSimulation


# ---------------------------------------------------------------------- export
def log_table(data: np.ndarray, froude: dict) -> tuple[list[str], np.ndarray]:
    """Columns for the CSV export: time, both runs' pose, errors, power [W] and energy [J, Wh model,
    Wh full scale], and the running ratio E_b/E_a (empty while E_a = 0)."""
    t = data[:, 0]
    names = ["t_s", "t_full_s"]
    cols = [t, t * froude["time"]]
    ratio_total = None
    totals = {}
    for r in RUNS:
        c = {k: data[:, LOG_COLS.index(f"{r}_{k}")] for k in LOG_RUN_COLS}
        pos_err = np.hypot(c["north"] - c["sp_north"], c["east"] - c["sp_east"])
        hdg_err = np.degrees(np.arctan2(np.sin(c["heading"] - c["sp_heading"]), np.cos(c["heading"] - c["sp_heading"])))
        p_tot = c["power_port"] + c["power_starboard"] + c["power_bow"]
        e_tot = c["energy_port"] + c["energy_starboard"] + c["energy_bow"]
        totals[r] = e_tot
        names += [f"{r}_north_m", f"{r}_east_m", f"{r}_heading_deg", f"{r}_setpoint_north_m", f"{r}_setpoint_east_m",
                  f"{r}_setpoint_heading_deg", f"{r}_position_error_m", f"{r}_heading_error_deg",
                  f"{r}_power_port_W", f"{r}_power_starboard_W", f"{r}_power_bow_W", f"{r}_power_total_W",
                  f"{r}_energy_port_J", f"{r}_energy_starboard_J", f"{r}_energy_bow_J", f"{r}_energy_total_J",
                  f"{r}_energy_total_Wh", f"{r}_energy_total_Wh_fullscale"]
        cols += [c["north"], c["east"], np.degrees(c["heading"]),
                 c["sp_north"], c["sp_east"], np.degrees(c["sp_heading"]),
                 pos_err, hdg_err, c["power_port"], c["power_starboard"], c["power_bow"], p_tot,
                 c["energy_port"], c["energy_starboard"], c["energy_bow"], e_tot,
                 e_tot / J_PER_WH, e_tot / J_PER_WH * froude["energy"]]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio_total = np.where(totals["a"] > 0, totals["b"] / np.where(totals["a"] > 0, totals["a"], 1.0), np.nan)
    names.append("ratio_energy_total_b_over_a")
    cols.append(ratio_total)
    return names, np.column_stack(cols)


def log_csv(data: np.ndarray, froude: dict, runs: dict | None = None) -> str:
    """The comparison's time series as CSV text (header row, then one row per logged step)."""
    import io
    names, table = log_table(data, froude)
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    for row in table:
        buf.write(",".join("" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")
    return buf.getvalue()


def log_plot_png(data: np.ndarray, froude: dict, runs: dict) -> bytes:
    """The comparison as a PNG: east position, position error, total power, energy (model and full
    scale) and the running energy ratio."""
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names, table = log_table(data, froude)
    col = {n: table[:, i] for i, n in enumerate(names)}
    t = col["t_s"]
    la, lb = (f"A: {runs['a']['label']}", f"B: {runs['b']['label']}") if runs else ("A", "B")
    fig, ax = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    style = {"a": dict(color="tab:blue", lw=1.2), "b": dict(color="tab:orange", lw=1.2)}
    for r, lab in (("a", la), ("b", lb)):
        ax[0, 0].plot(t, col[f"{r}_east_m"], label=lab + " east", **style[r])
        ax[0, 0].plot(t, col[f"{r}_north_m"], ls="--", label=lab + " north", **style[r])
        ax[0, 1].plot(t, col[f"{r}_position_error_m"] * 1e3, label=lab, **style[r])
        ax[0, 2].plot(t, col[f"{r}_power_total_W"], label=lab, **style[r])
        ax[1, 0].plot(t, col[f"{r}_power_bow_W"], label=lab + " bow", **style[r])
        ax[1, 0].plot(t, col[f"{r}_power_port_W"] + col[f"{r}_power_starboard_W"], ls="--", label=lab + " mains",
                      **style[r])
        ax[1, 1].plot(t, col[f"{r}_energy_total_Wh"] * 1e3, label=lab, **style[r])
    ax[1, 2].plot(t, col["ratio_energy_total_b_over_a"], "k", lw=1.2)
    ax[0, 0].set_ylabel("position [m]")
    ax[0, 1].set_ylabel("position error [mm]")
    ax[0, 2].set_ylabel("shaft power, total [W]")
    ax[1, 0].set_ylabel("shaft power [W]")
    ax[1, 1].set_ylabel("energy since start [mWh], model scale")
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
        a.set_xlabel(f"t [s] model scale (full scale ×√λ = {froude['time']:.3f})")
    fig.suptitle(f"Twin A/B comparison, λ = {froude['scale']:g}: {la} vs {lb}")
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
    `--step` m to starboard at t = 2 s, `--duration` s; prints the energies and ratios."""
    import argparse
    ap = argparse.ArgumentParser(prog="python -m sim.experiments.twin", description=main.__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="training")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--a", default="pinv", help="run A: method[:alpha_max_deg]")
    ap.add_argument("--b", default="rudder:32", help="run B: method[:alpha_max_deg]")
    ap.add_argument("--step", type=float, default=0.30, help="m to starboard at t = 2 s")
    ap.add_argument("--duration", type=float, default=60.0, help="s")
    ap.add_argument("--csv", type=Path)
    ap.add_argument("--png", type=Path)
    a = ap.parse_args(argv)
    twin = TwinSimulation(a.scenario, a.seed, _run_spec(a.a), _run_spec(a.b))
    while twin.t < 2.0 - 1e-9:
        if twin.dp.mode != "auto_position":
            twin.dp.request_mode("auto_position")
        twin.step()
    if twin.dp.mode != "auto_position":
        raise SystemExit("auto_position was not accepted within 2 s (no observer fix)")
    twin.dp.set_setpoint(0.0, a.step, 0.0)
    twin.run(a.duration - twin.t)
    s = twin.twin_summary()
    print(f"scenario {a.scenario}, seed {a.seed}, {twin.t:g} s; sway step {a.step:g} m at t = 2 s")
    for r in RUNS:
        e, ef, er = s["energy_wh"][r], s["energy_wh_full"][r], s["error"][r]
        print(f"  {r.upper()} {s['runs'][r]['label']:<28} E = {e['total'] * 1e3:8.4f} mWh model, "
              f"{ef['total'] / 1e3:7.2f} kWh full scale (mains {e['mains'] * 1e3:.4f}, bow {e['bow'] * 1e3:.4f} mWh); "
              f"final error {er['position'] * 1e3:.1f} mm")
    rat = s["ratio"]
    print("  E_B/E_A: " + ", ".join(f"{k} {v:.3f}" for k, v in rat.items() if v is not None)
          + f"   (Froude: energy x{s['froude']['energy']:.4g}, power x{s['froude']['power']:.4g}, "
            f"time x{s['froude']['time']:.4g})")
    if a.csv:
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        a.csv.write_text(log_csv(twin.log.array(max(1, int(round(0.1 / twin.dt)))), twin.froude))
    if a.png:
        a.png.parent.mkdir(parents=True, exist_ok=True)
        a.png.write_bytes(log_plot_png(twin.log.array(5), twin.froude, twin.run_config()))
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
