"""Fossen (2005) Sec. 12 on the S-175 data: retardation functions and fits (Figs. 14-15) and the 6-DOF
response in the paper's sea state (beam seas, JONSWAP H_s = 5 m, ω_p = 0.56 rad/s, spreading s = 4).

    python -m sim.experiments.unified_model [--vessel s175] [--duration 1800] [--seed 1]

Writes docs/img/unified_kernels.png, docs/img/unified_ab.png, docs/img/unified_seaway.png and
replaces its own marked section of docs/experiments.md. Reads only config/vessels/<vessel>-hydro.npz.
"""
from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

import numpy as np

from sim.hydro.data import HydroData
from sim.hydro.identify import extended_grid, from_arrays, kernel_cos, kernel_sin, kramers_kronig
from sim.plant.environment.wave_loads import WaveLoads, _interp_freq, _interp_heading
from sim.plant.unified import UnifiedPlant

ROOT = Path(__file__).resolve().parents[2]
DOF = ["surge", "sway", "heave", "roll", "pitch", "yaw"]
BEGIN, END = "<!-- unified-model:begin -->", "<!-- unified-model:end -->"


def impulse(f, t):
    from scipy.linalg import expm
    a, b, c = f.state_space()
    dt = t[1] - t[0]
    E = expm(a * dt)
    x, out = b.copy(), np.empty(len(t))
    for k in range(len(t)):
        out[k] = c @ x
        x = E @ x
    return out


def plot_kernels(d, mem, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.linspace(0.0, 40.0, 401)
    fig, axs = plt.subplots(3, 2, figsize=(10, 8))
    for i, ax in enumerate(axs.T.ravel()):
        f = next(x for x in mem.fits if x.i == i and x.j == i)
        ax.plot(t, kernel_cos(d.freqs, d.B[0, :, i, i], t), "k", lw=2, label="K(t) from B(ω), eq. (110)")
        ax.plot(t, kernel_sin(d.freqs, d.A[0, :, i, i], t, mem.a_inf[i, i]), "g:", lw=1.2, label="from A(ω), sine form")
        ax.plot(t, impulse(f, t), "r--", lw=1.5, label=f"fit, order {len(f.poles)}")
        ax.set_title(f"K{i + 1}{i + 1}(t) {DOF[i]}")
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{d.name}: retardation functions and state-space fits (cf. Fossen 2005, Fig. 14)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_ab(d, mem, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(6, 2, figsize=(10, 13))
    w = np.linspace(0.02, 6.0, 600)
    for i in range(6):
        f = next(x for x in mem.fits if x.i == i and x.j == i)
        H = f.response(w)
        g, bt = extended_grid(d.freqs, d.B[0, :, i, i], w_max=6.0)
        a1, a2 = axs[i]
        a1.plot(d.freqs, d.A[0, :, i, i], "ko", ms=3, label="data A(ω)")
        a1.plot(w, mem.a_inf[i, i] + H.imag / w, "r", label="fit A(∞) + Im K/ω")
        a1.plot(w, mem.a_inf[i, i] + kramers_kronig(d.freqs, d.B[0, :, i, i], w), "g--", lw=1,
                label="A(∞) + KK[B]: causal partner of the data's B")
        a1.axhline(mem.a_inf[i, i], color="b", ls=":", label="A(∞), Ogilvie (220)")
        a2.plot(d.freqs, d.B[0, :, i, i], "ko", ms=3, label="data B(ω)")
        a2.plot(g[g > d.freqs[-1]], bt[g > d.freqs[-1]], "b:", label="β/ω³ tail")
        a2.plot(w, H.real, "r", label="fit Re K")
        a2.plot(d.freqs, d.Bv[:, i, i], "g--", lw=1, label="viscous B_v (data)")
        a1.set_ylabel(f"A{i + 1}{i + 1}")
        a2.set_ylabel(f"B{i + 1}{i + 1}")
        for a in (a1, a2):
            a.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7)
    axs[0, 1].legend(fontsize=7)
    axs[-1, 0].set_xlabel("ω [rad/s]")
    axs[-1, 1].set_xlabel("ω [rad/s]")
    fig.suptitle(f"{d.name}: added mass and damping with the fits (cf. Fossen 2005, Fig. 15)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def frequency_response(plant, d, sea, k_pos, c_pos):
    """The linear frequency-domain model of the simulated system at each component: X_k = Z⁻¹F_k with
    Z = −ω²M + jω[D + C_pos + D_mem(jω)] + G + K_pos (the DP stand-in included), (6, N) complex."""
    pm, mem = plant.pm, from_arrays(d.extra, 0)
    Dm = mem.response(sea.omega)
    F = sea._Fa / sea.amp                                     # (6, N) complex at each β_k
    X = np.empty_like(F)
    for k, w in enumerate(sea.omega):
        Z = -w ** 2 * pm.M + 1j * w * (pm.D + c_pos + Dm[k]) + pm.G + k_pos
        X[:, k] = np.linalg.solve(Z, F[:, k])
    return X


def synthesise(X, sea, t) -> np.ndarray:
    """Σ_k a_k |X_k| cos(ω_k t + ∠X_k + ε_k) on the time grid t: the linear prediction of this record."""
    out = np.zeros((len(t), X.shape[0]))
    c = X * sea.amp
    for k0 in range(0, len(t), 2000):
        z = np.exp(1j * (np.outer(t[k0:k0 + 2000], sea.omega_e) + sea.phase))
        out[k0:k0 + 2000] = (z @ c.T).real
    return out


def seaway(d, duration, seed, dt=0.05, n_dir=9, drift=True):
    plant = UnifiedPlant.from_hydro(d)
    sea = WaveLoads.jonswap_sea(d, 5.0, 0.56, math.pi / 2, np.random.default_rng(seed), n_freq=60,
                                n_dir=n_dir, s=4, drift=drift)
    n = int(round(duration / dt))
    eta, taus = np.empty((n, 6)), np.empty((n, 6))
    zeta = np.empty(n)
    # Keep the mean position with a soft spring-damper in surge/sway/yaw (natural period 63 s, critical
    # damping; a stand-in for DP), so drift does not carry the vessel away. It acts on no other DOF.
    k_pos = np.diag([d.mass * 0.01, d.mass * 0.01, 0, 0, 0, d.MRB[5, 5] * 0.01])
    c_pos = 2 * np.sqrt(k_pos * np.diag(plant.pm.M))
    for k in range(n):
        tau_env = sea.tau(plant.t, plant.eta[5])
        tau = -k_pos @ plant.eta - c_pos @ plant.nu
        plant.step(tau, tau_env, dt)
        eta[k], taus[k], zeta[k] = plant.eta, tau_env, sea.elevation(plant.t)
    t = dt * np.arange(1, n + 1)
    X = frequency_response(plant, d, sea, k_pos, c_pos)
    lin = synthesise(X, sea, t)
    std_model = np.sqrt(0.5 * (sea.amp ** 2 * np.abs(X) ** 2).sum(axis=1))
    Xd = _interp_heading(_interp_freq(d.motion_rao, d.freqs, sea.omega, True), d.headings, sea.beta, True)
    std_data = np.sqrt(0.5 * (sea.amp ** 2 * np.abs(Xd) ** 2).sum(axis=1))
    return t, eta, taus, zeta, lin, std_model, std_data, sea


def kernel_nrms(d, f, t) -> float:
    """rms(K_fit(t) − K(t) of (110)) / rms(K(t) of (110)) over t (the impulse-response check)."""
    kc = kernel_cos(d.freqs, d.B[0, :, f.i, f.j], t)
    return float(np.sqrt(np.mean((impulse(f, t) - kc) ** 2) / np.mean(kc ** 2)))


def plot_seaway(t, eta, lin, taus, zeta, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(5, 1, figsize=(10, 10), sharex=True)
    m = (t >= 200) & (t <= 500)
    axs[0].plot(t[m], zeta[m], "k", lw=0.8)
    axs[0].set_ylabel("ζ at O [m]")
    for ax, i, u in ((axs[1], 2, "heave [m]"), (axs[2], 3, "roll [deg]"), (axs[3], 4, "pitch [deg]")):
        f = 1.0 if i == 2 else 180 / math.pi
        ax.plot(t[m], f * eta[m, i], lw=0.9, label="6-DOF plant (time domain)")
        ax.plot(t[m], f * lin[m, i], "k--", lw=0.7, label="linear frequency-domain prediction")
        ax.set_ylabel(u)
    axs[1].legend(fontsize=7, loc="upper right")
    for i, c in zip((1, 2, 5), ("C0", "C1", "C2"), strict=True):
        peak = np.abs(taus[:, i]).max()
        axs[4].plot(t[m], taus[m, i] / peak, c, lw=0.6, label=f"τ{i + 1} / {peak:.2g}")
    axs[4].set_ylabel("wave force (norm.)")
    axs[4].legend(fontsize=7, loc="upper right")
    axs[-1].set_xlabel("t [s]")
    for a in axs:
        a.grid(alpha=0.3)
    fig.suptitle("S-175, zero speed, beam seas, JONSWAP Hs = 5 m, ωp = 0.56 rad/s, spreading s = 4")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_section(text: str, path: Path) -> None:
    old = path.read_text() if path.exists() else "# Experiments\n"
    block = f"{BEGIN}\n{text.rstrip()}\n{END}\n"
    if BEGIN in old:
        new = re.sub(re.escape(BEGIN) + r".*?" + re.escape(END) + r"\n?", lambda _: block, old, flags=re.S)
    else:
        new = old.rstrip() + "\n\n" + block
    path.write_text(new)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vessel", default="s175")
    ap.add_argument("--duration", type=float, default=1800.0)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    d = HydroData.load(ROOT / "config" / "vessels" / f"{args.vessel}-hydro.npz")
    mem = from_arrays(d.extra, 0)
    img = ROOT / "docs" / "img"
    img.mkdir(parents=True, exist_ok=True)
    plot_kernels(d, mem, img / "unified_kernels.png")
    plot_ab(d, mem, img / "unified_ab.png")
    t, eta, taus, zeta, lin, sm, sd, sea = seaway(d, args.duration, args.seed)
    plot_seaway(t, eta, lin, taus, zeta, img / "unified_seaway.png")
    keep = t > 200.0
    ss, sl = eta[keep].std(axis=0), lin[keep].std(axis=0)
    s0 = seaway(d, args.duration, args.seed, drift=False)[1][keep].std(axis=0)   # same record, no drift
    tk = np.linspace(0.0, 40.0, 801)
    run = (f"python -m sim.experiments.unified_model --vessel {args.vessel} --duration {args.duration:g}"
           f" --seed {args.seed}")
    lines = [
        "## Unified seaway model on the S-175 (Fossen 2005, Sec. 12)", "",
        f"`{run}` (also in `make experiments`). Data: MSS ShipX files, zero speed; model, identification and"
        " conventions in docs/unified-model.md.", "",
        "Fluid-memory fits against the target K(jω) = B(ω) + jω[A(ω) − A(∞)], each with its own A(∞) (ours:"
        " Ogilvie's relation (220); MSS: the `MA` of the shipped `…ABC.mat`). Band error = max over 0.2–2 rad/s"
        " of |fit − target| / max over 0.2–2 rad/s of |target|. K(t) NRMS = rms(K_fit − K) / rms(K) over"
        " 0–40 s, K from B(ω) by (110):", "",
        "| pair | order | band error, ours | band error, MSS | A(∞) ours / MSS | K(t) NRMS |",
        "|---|---|---|---|---|---|"]
    mss, ma = d.extra.get("mss_err"), d.extra.get("mss_a_inf")
    for f in mem.fits:
        if f.i <= f.j:
            m = "–" if mss is None or np.isnan(mss[f.i, f.j]) else f"{100 * mss[f.i, f.j]:.1f} %"
            r = "–" if ma is None else f"{f.a_inf / ma[f.i, f.j]:.3f}"
            k = f"{kernel_nrms(d, f, tk):.2f}" if f.i == f.j else ""
            lines.append(f"| {f.i + 1}{f.j + 1} | {len(f.poles)} | {100 * f.err:.1f} % | {m} | {r} | {k} |")
    lines += [
        "", "Heave (33) and pitch (55) are the pairs whose data are not a causal pair (docs/unified-model.md §4):"
        " the fit is a compromise between A(ω) and B(ω). Its K(t) stays close to the one from B(ω) by (110)"
        " (NRMS above), while the sine form from the data's A(ω) (dotted) departs near t = 0.",
        "", "![K(t)](img/unified_kernels.png)", "", "![A, B](img/unified_ab.png)", "",
        f"Sea state: {sea.omega.size} components (60 frequency bins × 9 directions, each with its own frequency,"
        f" cos^8 spreading about beam seas from port), {args.duration:g} s at dt = 0.05 s (RK4), statistics after"
        " 200 s. Surge, sway and yaw are held by a soft spring-damper (natural period 63 s, critical damping)"
        " standing in for DP. Linear prediction: the same components through the frequency-domain model of the"
        " simulated system, −ω²M + jω[D + D_mem(jω)] + G plus the spring-damper, as a time series over the same"
        " window (same record) and as the ensemble value Σ a²|X|²/2. Data motion RAO: ShipX's RAOs of the free"
        " vessel, ensemble value.", "",
        "| DOF | std, 6-DOF simulation | same, drift off | std, linear prediction of the same record |"
        " std, ensemble | std, data motion RAO (free vessel) |", "|---|---|---|---|---|---|"]
    for i, u in ((2, "m"), (3, "deg"), (4, "deg")):
        f = 1.0 if i == 2 else 180 / math.pi
        lines.append(f"| {DOF[i]} [{u}] | {f * ss[i]:.3f} | {f * s0[i]:.3f} | {f * sl[i]:.3f} | {f * sm[i]:.3f} |"
                     f" {f * sd[i]:.3f} |")
    diff = max(abs(ss[i] / sl[i] - 1.0) for i in (2, 3, 4))
    diff0 = max(abs(s0[i] / sl[i] - 1.0) for i in (2, 3, 4))
    lines += ["", f"Simulation and linear prediction of the same record differ by at most {100 * diff:.1f} % in std"
              f" (heave, roll, pitch), {100 * diff0:.1f} % with the second-order drift off: the plant integrates"
              " what the frequency-domain model predicts, and the rest is the slow drift motion (coupled into"
              " roll through sway), which the linear prediction leaves out. The ensemble column differs from"
              " the record by the sampling variability of one 1600 s record. The data's motion RAO gives a"
              " different roll: ShipX computed it with its own"
              " amplitude-dependent viscous roll damping, and its roll equation does not close with the shipped"
              " A, B, C (docs/unified-model.md §4).", "", "![seaway](img/unified_seaway.png)"]
    write_section("\n".join(lines), ROOT / "docs" / "experiments.md")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
