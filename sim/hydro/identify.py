"""Fluid-memory identification: K(t) and a stable, passive state-space fit per DOF pair.

    python -m sim.hydro.identify <file.mat> -o config/vessels/<name>-hydro.npz [--mss <fileABC.mat>]

Target (Fossen (2005) eqs. (220), (221), (226)): K(jω) = [B(ω) − B(∞)] + jω[A(ω) − A(∞)], the
transfer function of μ = ∫K(t−τ)ν(τ)dτ. B(∞) = 0 (potential damping decays as β/ω³, Fig. 15), so
D_r = 0 and the DC gain is B(0). A(∞) is unknown for strip-theory data: it is fitted jointly,
H(s) = s A(∞) + K(s), with K(s) = Σ r_k/(s − p_k) by vector fitting (Gustavsen–Semlyen 1999,
own implementation): poles relocated by linear least squares, unstable poles reflected, residues
and A(∞) refitted with the poles fixed. Order ≤ 5 per pair, the lowest that reaches 1 % error.
A(∞) is cross-checked with Ogilvie's relation (220) in the experiment (docs/experiments.md).
Passivity: Re K(jω) ≥ 0 on a dense grid for every diagonal pair, enforced (if violated) by a
least-squares fit of the residues under those linear constraints (SLSQP).

Forward speed (U > 0, Fossen (2005) eq. (108) with J* = I, O on the waterline): the real part of the
target is Ñ(ω) − Ñ(∞), Ñ = B + U A L*; the imaginary part keeps ω[A − A(∞)] and drops the
−(U/ω²) B L* term of (107), which is singular at ω = 0 (docs/unified-model.md §5).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BAND = (0.2, 2.0)          # rad/s, where the fit error is judged
PASSIVE_MARGIN = 0.0       # Re K(jω) ≥ 0 on the grid (SLSQP meets it to ~1e-5 of the peak)
ORDER_MAX = 5
TOL = 0.01


# --- retardation functions -------------------------------------------------------------------------

def extended_grid(w: np.ndarray, y: np.ndarray, w_max: float = 40.0, dw: float = 0.005):
    """y(ω) on a uniform grid 0..w_max: linear inside the data, constant below ω_1, β/ω³ tail above ω_N."""
    g = np.arange(0.0, w_max + dw / 2, dw)
    out = np.interp(g, w, y)
    hi = g > w[-1]
    out[hi] = y[-1] * (w[-1] / g[hi]) ** 3
    return g, out


def kernel_cos(w, b, t, b_inf: float = 0.0) -> np.ndarray:
    """K(t) = (2/π)∫₀^∞ [B(ω) − B(∞)] cos ωt dω (Fossen (2005) eq. (110)), trapezoidal rule."""
    g, bb = extended_grid(w, b)
    f = (bb - b_inf)[None, :] * np.cos(np.outer(t, g))
    return (2.0 / np.pi) * np.trapezoid(f, g, axis=1)


def kernel_sin(w, a, t, a_inf: float) -> np.ndarray:
    """K(t) = −(2/π)∫₀^∞ ω[A(ω) − A(∞)] sin ωt dω (Fossen (2005) Sec. 3.2). Above the last frequency
    A − A(∞) decays as 1/ω² (the Kramers–Kronig partner of the β/ω³ damping tail); that tail,
    ∫ (d/ω) sin ωt dω = d (π/2 − Si(ω_N t)), is added in closed form since it converges slowly."""
    from scipy.special import sici
    t = np.asarray(t, dtype=float)
    dw = 0.005
    g = np.linspace(0.0, w[-1], int(np.ceil(w[-1] / dw)) + 1)
    da = np.interp(g, w, a) - a_inf
    f = (g * da)[None, :] * np.sin(np.outer(t, g))
    body = np.trapezoid(f, g, axis=1)
    d = w[-1] ** 2 * (a[-1] - a_inf)
    tail = d * (np.pi / 2 - sici(w[-1] * t)[0])
    return -(2.0 / np.pi) * (body + tail)


# --- rational fits ---------------------------------------------------------------------------------

@dataclass
class PairFit:
    i: int
    j: int
    poles: np.ndarray      # (n,) complex, conjugate pairs adjacent
    residues: np.ndarray   # (n,) complex
    a_inf: float
    err: float             # max |fit − target| / max |target| over BAND

    def response(self, w) -> np.ndarray:
        """K(jω) of the fit (without the s A(∞) term)."""
        s = 1j * np.asarray(w, dtype=float)
        return np.sum(self.residues[None, :] / (s[:, None] - self.poles[None, :]), axis=1)

    def state_space(self):
        """Real (A_r, B_r, C_r), D_r = 0: a modal realisation (real poles 1×1, conjugate pairs 2×2)."""
        return realise(self.poles, self.residues)


def _basis(s: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Real-parameter partial-fraction basis: one column per real pole, two per conjugate pair."""
    cols, k = [], 0
    while k < len(poles):
        p = poles[k]
        if abs(p.imag) < 1e-12 * max(1.0, abs(p)):
            cols.append(1.0 / (s - p.real))
            k += 1
        else:
            cols.append(1.0 / (s - p) + 1.0 / (s - np.conj(p)))
            cols.append(1j / (s - p) - 1j / (s - np.conj(p)))
            k += 2
    return np.array(cols).T


def _residues_from(x: np.ndarray, poles: np.ndarray) -> np.ndarray:
    r, k, m = [], 0, 0
    while k < len(poles):
        if abs(poles[k].imag) < 1e-12 * max(1.0, abs(poles[k])):
            r.append(x[m] + 0j)
            k, m = k + 1, m + 1
        else:
            c = x[m] + 1j * x[m + 1]
            r += [c, np.conj(c)]
            k, m = k + 2, m + 2
    return np.array(r)


def _stack(M: np.ndarray) -> np.ndarray:
    return np.vstack([M.real, M.imag])


def _initial_poles(n: int, lo: float, hi: float, zeta: float) -> np.ndarray:
    """Complex pairs spread log-uniformly over [lo, hi] with damping ratio ~zeta (a real pole at lo if n is odd)."""
    beta = np.geomspace(lo, hi, max(n // 2, 1))
    p = []
    for b in beta[: n // 2]:
        p += [complex(-zeta * b, b), complex(-zeta * b, -b)]
    if n % 2:
        p.append(complex(-lo, 0.0))
    return np.array(p)


STARTS = ((0.1, 3.0, 0.1), (0.03, 2.0, 0.5), (0.3, 1.5, 0.3))   # (lo, hi, ζ) of the initial poles


def vector_fit(w, h, n: int, with_sA: bool, iters: int = 10, start=STARTS[0]):
    """Fit h(jω) ≈ [s e] + Σ r_k/(s − p_k) with stable poles. Returns (poles, residues, e)."""
    s = 1j * w
    poles = _initial_poles(n, *start)
    for _ in range(iters):
        Phi = _basis(s, poles)
        cols = [Phi] + ([s[:, None]] if with_sA else []) + [-h[:, None] * Phi]
        Mtx = np.hstack(cols)
        x, *_ = np.linalg.lstsq(_stack(Mtx), np.concatenate([h.real, h.imag]), rcond=None)
        ct = x[-Phi.shape[1]:]
        # Zeros of σ(s) = 1 + Σ c̃_k φ_k(s) are the new poles: eig(A − b c̃ᵀ) in the real realisation.
        Ar, Br, Cr = realise(poles, _residues_from(ct, poles))
        z = np.linalg.eigvals(Ar - np.outer(Br, Cr))
        z = np.where(z.real > 0, -z.real + 1j * z.imag, z)                 # reflect unstable poles
        z = np.where(np.abs(z.real) < 1e-4, -1e-4 + 1j * z.imag, z)
        poles = _sort_pairs(z)
    r, e = fixed_pole_fit(w, h, poles, with_sA)
    return poles, r, e


def _sort_pairs(z: np.ndarray) -> np.ndarray:
    real = sorted([p.real for p in z if abs(p.imag) < 1e-9])
    cplx = sorted([p for p in z if p.imag >= 1e-9], key=lambda p: abs(p))
    out = [complex(p, 0.0) for p in real]
    for p in cplx:
        out += [p, np.conj(p)]
    # An odd count of complex poles cannot happen for a real system; drop strays defensively.
    return np.array(out[: len(z)])


def fixed_pole_fit(w, h, poles, with_sA: bool, constrain: np.ndarray | None = None, weights=None):
    """Residues (and e) by linear least squares with the poles fixed; if `constrain` holds frequencies,
    Re K(jω) ≥ 0 is imposed there (passivity of a diagonal pair)."""
    s = 1j * w
    Phi = _basis(s, poles)
    Mtx = np.hstack([Phi] + ([s[:, None]] if with_sA else []))
    if weights is not None:
        Mtx, h = Mtx * weights[:, None], h * weights
    Ms, hs = _stack(Mtx), np.concatenate([h.real, h.imag])
    x, *_ = np.linalg.lstsq(Ms, hs, rcond=None)
    if constrain is not None:
        G = _basis(1j * constrain, poles).real
        G = np.hstack([G] + ([np.zeros((len(constrain), 1))] if with_sA else []))
        eps = PASSIVE_MARGIN * (np.abs(h).max() or 1.0)
        if (G @ x).min() < eps:
            from scipy.optimize import minimize
            sc = np.abs(x).max() or 1.0
            res = minimize(lambda y: float(np.sum((Ms @ (y * sc) - hs) ** 2)), x / sc,
                           jac=lambda y: 2.0 * sc * Ms.T @ (Ms @ (y * sc) - hs), method="SLSQP",
                           constraints=[{"type": "ineq", "fun": lambda y: G @ y - eps / sc, "jac": lambda y: G}],
                           options={"maxiter": 500, "ftol": 1e-14})
            x = res.x * sc
    nb = Phi.shape[1]
    return _residues_from(x[:nb], poles), (float(x[nb]) if with_sA else 0.0)


def realise(poles, residues):
    """Modal real realisation of Σ r_k/(s − p_k): blocks [[σ, ω], [−ω, σ]] for p = σ ± jω."""
    n = len(poles)
    A, B, C = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    k = 0
    while k < n:
        p, r = poles[k], residues[k]
        if abs(p.imag) < 1e-12 * max(1.0, abs(p)):
            A[k, k], B[k], C[k] = p.real, 1.0, r.real
            k += 1
        else:
            sg, om = p.real, p.imag
            A[k:k + 2, k:k + 2] = [[sg, om], [-om, sg]]
            # r/(s−p) + r̄/(s−p̄) = C (sI − A)⁻¹ B with B = [0, 2]ᵀ... derived for this block:
            B[k:k + 2] = [0.0, 2.0]
            C[k:k + 2] = [-r.imag, r.real]
            k += 2
    return A, B, C


def ss_response(A, B, C, w) -> np.ndarray:
    return np.array([C @ np.linalg.solve(1j * x * np.eye(len(B)) - A, B) for x in np.atleast_1d(w)])


def band_error(w, target, fit) -> float:
    """max over BAND of |fit − target| / max over BAND of |target| (0 where the target vanishes)."""
    m = (w >= BAND[0]) & (w <= BAND[1])
    scale = np.abs(target[m]).max()
    return float(np.abs(fit[m] - target[m]).max() / scale) if scale > 0 else 0.0


PASSIVITY_GRID = np.concatenate([np.linspace(0.0, 5.0, 501), np.geomspace(5.0, 500.0, 200)])


def with_tail(w, a, b, a_inf, n_tail: int = 12, factor: float = 5.0):
    """The data plus pseudo-data to factor·ω_N: B ~ β/ω³ and A − A(∞) ~ 1/ω² (the same tails as the
    kernels), so the fit does not invent resonances above the last frequency."""
    wt = np.geomspace(w[-1], factor * w[-1], n_tail + 1)[1:]
    bt = b[-1] * (w[-1] / wt) ** 3
    at = a_inf + (a[-1] - a_inf) * (w[-1] / wt) ** 2
    return np.concatenate([w, wt]), np.concatenate([a, at]), np.concatenate([b, bt])


def _weights(we):
    """Least-squares row weights: the judged band counts 3×, the rest of the data and the tail 1×."""
    return np.where((we >= BAND[0]) & (we <= BAND[1]), 3.0, 1.0)


def refine(we, h, poles, wt):
    """Variable projection: stable poles p = −e^a (± j e^b) moved by nonlinear least squares, the
    residues solved linearly inside; keeps the pole structure of the vector fit."""
    from scipy.optimize import least_squares
    real = [abs(p.imag) < 1e-12 * max(1.0, abs(p)) for p in poles[::1]]
    x0, k = [], 0
    while k < len(poles):
        if real[k]:
            x0.append(np.log(max(-poles[k].real, 1e-4)))
            k += 1
        else:
            x0 += [np.log(max(-poles[k].real, 1e-4)), np.log(abs(poles[k].imag))]
            k += 2

    def unpack(x):
        x = np.clip(x, -9.0, 4.0)
        out, k, m = [], 0, 0
        while k < len(poles):
            if real[k]:
                out.append(complex(-np.exp(x[m]), 0.0))
                k, m = k + 1, m + 1
            else:
                p = complex(-np.exp(x[m]), np.exp(x[m + 1]))
                out += [p, np.conj(p)]
                k, m = k + 2, m + 2
        return np.array(out)

    def resid(x):
        Phi = _basis(1j * we, unpack(x)) * wt[:, None]
        M, y = _stack(Phi), np.concatenate([(h * wt).real, (h * wt).imag])
        c, *_ = np.linalg.lstsq(M, y, rcond=None)
        return M @ c - y

    sol = least_squares(resid, np.array(x0), method="lm", max_nfev=200 * (len(x0) + 1))
    return unpack(sol.x)


def _fit_fixed_ainf(w, a, b, i, j, n, a_inf, polish: bool = False):
    we, ae, be = with_tail(w, a, b, a_inf)
    h = be + 1j * we * (ae - a_inf)
    scale = np.abs(h).max() or 1.0
    wt = _weights(we)
    target = b + 1j * w * (a - a_inf)
    best = None
    for start in STARTS:
        poles, r, _ = vector_fit(we, h / scale, n, with_sA=False, start=start)
        if polish:
            poles = refine(we, h / scale, poles, wt)
        r, _ = fixed_pole_fit(we, h / scale, poles, False, constrain=PASSIVITY_GRID if i == j else None, weights=wt)
        r = r * scale
        fit = np.sum(r[None, :] / (1j * w[:, None] - poles[None, :]), axis=1)
        cand = PairFit(i, j, poles, r, float(a_inf), band_error(w, target, fit))
        if best is None or cand.err < best.err:
            best = cand
    return best


def _ainf_bounds(a, span):
    """A(∞) near the last data point, on the side the curve is heading (within one data span)."""
    slope = a[-1] - a[-2]
    lo, hi = a[-1] - 0.25 * span, a[-1] + 0.25 * span
    return (lo, a[-1] + span) if slope > 0 else (a[-1] - span, hi)


def fit_pair(w, a, b, i, j, a_inf=None):
    """Best fit of order 2..5 for one pair: the lowest reaching TOL, else the smallest error.
    With a_inf None, A(∞) is the value that minimises the band error (bounded scalar search
    around the high-frequency data: A(ω) has not converged at the last frequency)."""
    from scipy.optimize import minimize_scalar
    span = float(np.ptp(a)) or abs(float(a[-1])) or 1.0
    best = None
    for n in range(2, ORDER_MAX + 1):
        if a_inf is None:
            res = minimize_scalar(lambda x: _fit_fixed_ainf(w, a, b, i, j, n, x).err,
                                  bounds=_ainf_bounds(a, span), method="bounded",
                                  options={"xatol": 1e-4 * span, "maxiter": 40})
            cand = _fit_fixed_ainf(w, a, b, i, j, n, res.x)
        else:
            cand = _fit_fixed_ainf(w, a, b, i, j, n, a_inf)
        if cand.err >= TOL and a_inf is None:
            cand2 = _fit_fixed_ainf(w, a, b, i, j, n, cand.a_inf, polish=True)
            cand = cand2 if cand2.err < cand.err else cand
        if cand.err >= 4 * TOL and a_inf is None and n == ORDER_MAX:
            # Last resort: search A(∞) again with the polished fit inside (slow, rarely needed).
            res = minimize_scalar(lambda x: _fit_fixed_ainf(w, a, b, i, j, n, x, polish=True).err,
                                  bounds=_ainf_bounds(a, span), method="bounded",
                                  options={"xatol": 1e-3 * span, "maxiter": 15})
            cand2 = _fit_fixed_ainf(w, a, b, i, j, n, res.x, polish=True)
            cand = cand2 if cand2.err < cand.err else cand
        if best is None or cand.err < best.err - 1e-4:
            best = cand
        if cand.err < TOL:
            break
    return best


def pair_mask(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Pairs with data: nonzero somewhere in frequency."""
    return (np.abs(A).max(axis=0) > 0) | (np.abs(B).max(axis=0) > 0)


def n_tilde(A, B, U: float):
    """Ñ = B + U A L* and the matching added mass, with J* = I (Fossen (2005) eqs. (87), (108))."""
    N = B.copy()
    N[..., :, 5] += U * A[..., :, 1]
    N[..., :, 4] -= U * A[..., :, 2]
    return N


@dataclass
class MemoryModel:
    """All pairs of one speed: A(∞) (6×6), fits and the stacked block-diagonal state space."""
    a_inf: np.ndarray
    fits: list

    def stacked(self):
        """(A_r, B_r, C_r) with B_r: (n, 6) from ν, C_r: (6, n) to μ (Fossen (2005) eqs. (143), (144))."""
        blocks = [(f.i, f.j) + f.state_space() for f in self.fits]
        n = sum(len(b[3]) for b in blocks)
        Ar, Br, Cr = np.zeros((n, n)), np.zeros((n, 6)), np.zeros((6, n))
        k = 0
        for i, j, a, b, c in blocks:
            m = len(b)
            Ar[k:k + m, k:k + m], Br[k:k + m, j], Cr[i, k:k + m] = a, b, c
            k += m
        return Ar, Br, Cr

    def response(self, w) -> np.ndarray:
        """D_mem(jω), (len(w), 6, 6)."""
        out = np.zeros((len(w), 6, 6), dtype=complex)
        for f in self.fits:
            out[:, f.i, f.j] = f.response(w)
        return out


def identify_speed(w, A, B, U: float = 0.0, a_inf0: np.ndarray | None = None) -> MemoryModel:
    """Fit every pair with data at one speed. At U > 0, A(∞) of the zero-speed pass (a_inf0) is
    reused: the infinite-frequency added mass does not depend on speed in strip theory."""
    mask = pair_mask(A, B)
    a_inf = np.zeros((6, 6)) if a_inf0 is None else np.array(a_inf0)
    fits = []
    done = {}
    for i in range(6):
        if U > 0.0:
            break
        for j in range(6):
            if not mask[i, j]:
                continue
            if U == 0.0 and (j, i) in done:          # A, B symmetric: mirror the fit of (j, i)
                f = done[(j, i)]
                fits.append(PairFit(i, j, f.poles, f.residues, f.a_inf, f.err))
                a_inf[i, j] = f.a_inf
                continue
            f = fit_pair(w, A[:, i, j], B[:, i, j], i, j)
            done[(i, j)] = f
            fits.append(f)
            a_inf[i, j] = f.a_inf
    if U > 0.0:
        # Ñ(ω) − Ñ(∞) per pair (Fossen (2005) eqs. (108), (110)); Ñ(∞) = U A(∞) L* sits in D.
        N, Ninf = n_tilde(A, B, U), n_tilde(a_inf[None], np.zeros((1, 6, 6)), U)[0]
        fits = []
        for i in range(6):
            for j in range(6):
                nij = N[:, i, j] - Ninf[i, j]
                if np.abs(A[:, i, j]).max() > 0 or np.abs(nij).max() > 0:
                    fits.append(fit_pair(w, A[:, i, j], nij, i, j, a_inf=a_inf[i, j]))
    return MemoryModel(a_inf, fits)


def to_arrays(models: list[MemoryModel]) -> dict:
    """Flatten the fits of all speeds into plain arrays for the .npz."""
    rows, poles, res = [], [], []
    for v, m in enumerate(models):
        for f in m.fits:
            rows.append((v, f.i, f.j, len(f.poles), f.err))
            poles.append(f.poles)
            res.append(f.residues)
    return {"mem_rows": np.array(rows, dtype=float), "mem_poles": np.concatenate(poles),
            "mem_residues": np.concatenate(res), "a_inf": np.stack([m.a_inf for m in models])}


def from_arrays(extra: dict, speed: int) -> MemoryModel:
    rows, p, r = extra["mem_rows"], extra["mem_poles"], extra["mem_residues"]
    fits, k = [], 0
    for v, i, j, n, err in rows:
        n = int(n)
        if int(v) == speed:
            fits.append(PairFit(int(i), int(j), p[k:k + n], r[k:k + n], float(extra["a_inf"][speed][int(i), int(j)]), float(err)))
        k += n
    return MemoryModel(np.asarray(extra["a_inf"][speed]), fits)


def mss_errors(path, w, A, B, a_inf) -> np.ndarray:
    """Band error of the MSS fits (…ABC.mat) against the same target, with MSS's own A(∞); (6, 6), NaN
    where MSS has no model."""
    from scipy.io import loadmat
    v = loadmat(str(path), squeeze_me=True, struct_as_record=False)["vesselABC"]
    out = np.full((6, 6), np.nan)
    for i in range(6):
        for j in range(6):
            a = np.atleast_2d(np.asarray(v.Ar[i, j], dtype=float))
            if a.size < 2:
                continue
            b = np.asarray(v.Br[i, j], dtype=float).ravel()
            c = np.asarray(v.Cr[i, j], dtype=float).ravel()
            fit = ss_response(a, b, c, w)
            target = B[:, i, j] + 1j * w * (A[:, i, j] - float(np.asarray(v.MA)[i, j]))
            out[i, j] = band_error(w, target, fit)
    return out, np.asarray(v.MA, dtype=float)


def main(argv=None) -> None:
    from sim.hydro.data import read_mat
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mat")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--mss", help="the MSS …ABC.mat fit to compare with (default: beside the input)")
    args = ap.parse_args(argv)
    d = read_mat(args.mat)
    models = []
    for v, U in enumerate(d.velocities):
        m = identify_speed(d.freqs, d.A[v], d.B[v], float(U), models[0].a_inf if v else None)
        models.append(m)
        worst = max(f.err for f in m.fits)
        print(f"U = {U:6.3f} m/s: {len(m.fits)} pairs, {sum(len(f.poles) for f in m.fits)} states, "
              f"worst band error {100 * worst:.2f} %")
    d.extra.update(to_arrays(models))
    mss = Path(args.mss) if args.mss else Path(args.mat).with_name(Path(args.mat).stem + "ABC.mat")
    if mss.exists():
        err, ma = mss_errors(mss, d.freqs, d.A[0], d.B[0], models[0].a_inf)
        d.extra["mss_err"], d.extra["mss_a_inf"] = err, ma
        print("pair  ours%   MSS%")
        for f in models[0].fits:
            print(f"{f.i + 1}{f.j + 1}   {100 * f.err:6.2f} {100 * err[f.i, f.j]:6.2f}  (n={len(f.poles)})")
    d.save(args.out)
    print(f"wrote {args.out} ({Path(args.out).stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
