"""Fluid-memory identification: K(t), A(∞) and a stable, passive state-space fit per DOF pair.

    python -m sim.hydro.identify <file.mat> -o config/vessels/<name>-hydro.npz [--mss <fileABC.mat>]

Zero speed. Target (Fossen (2005) eqs. (220), (221), (226)): K(jω) = [B(ω) − B(∞)] + jω[A(ω) − A(∞)],
the transfer function of μ = ∫K(t−τ)ν(τ)dτ, with B(∞) = 0 (potential damping decays as β/ω³,
Fig. 15), so D_r = 0 and the DC gain is B(0).
- A(∞) by Ogilvie's relation (220) with K from (226): A(∞) = A(ω) + (1/ω)∫K(t) sin ωt dt, which is
  A(ω) − (2/π) PV∫ B(x)/(x² − ω²) dx (Kramers–Kronig); the median over the judged band of the
  per-frequency values (flat to 0.4–2.3 % where the data are causal, docs/unified-model.md §4).
- Pseudo-data where the data are not trusted (`with_tail`): the causal A − A(∞) = KK[B] below and at
  ω_1 and above ω_N, B held below ω_1 and ~β/ω³ above ω_N.
- K(s) = Σ r_k/(s − p_k), order 2..7 per pair: vector fitting (Gustavsen–Semlyen 1999, own code)
  for starting poles, then the poles by bounded nonlinear least squares (damping ratio ≥ ZETA_MIN,
  so no near-undamped artefacts ring in K(t)) with the residues solved linearly inside, the band rows
  reweighted toward the minimax error (Lawson), the high-frequency asymptote of Re K constrained
  (positive on the diagonal, 1/ω⁴ for couplings). The lowest order within TOL, else the best.
- Passivity: Re D_mem(jω) positive semidefinite on a dense grid for every coupled block ({1},
  {2, 4, 6}, {3, 5}), enforced by the smallest weighted change of the residues (eigenvalue
  linearisation, least-distance programming by NNLS), iterated until the grid is clean.

Forward speed (U > 0, eqs. (108), (110) with J* = I, O on the waterline): the data's A, B at speed are
the seakeeping-frame strip-theory coefficients. The memory is defined by Ñ(ω) − Ñ(∞), Ñ = B + U A L*
(bounded as ω → 0: the U/ω² terms cancel), through the cosine transform (110); its frequency response
is Ñ − Ñ(∞) + jω·KK[Ñ − Ñ(∞)], the causal completion, which is fitted. Ñ(∞) = U A(∞) L* with A(∞) of
the zero-speed pass (the U/ω² terms vanish at ∞). Not symmetric, not required passive.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BAND = (0.2, 2.0)          # rad/s, where the fit error is judged
ORDER_MAX = 7
TOL = 0.002                # stop raising the order once the band error is below this
GAIN = 1e-3                # a higher order (or another start) must lower the band error by this much
RETRY = 0.02               # band error after the passivity correction above which a block is refitted
C_MIN = 0.04               # least high-frequency asymptote of a diagonal Re K, in units of B(ω_N) ω_N²
ZETA_MIN = 0.2             # least damping ratio of a fitted pole pair
POLE_RANGE = (0.01, 15.0)  # rad/s, bounds of the pole magnitudes (15 = the tail's end; RK4 stable to dt 0.18 s)
W_OUT, W_TAIL = 0.1, 1.0   # least-squares weights of the data outside the band and of the pseudo-data
W_KEEP_OUT = 0.1           # weight of the rows outside the band in the passivity correction's objective
PASSIVE_EPS = 1e-6         # margin of the passivity constraint (scaled units, decaying as 1/ω² above 3 rad/s)
PASSIVITY_GRID = np.concatenate([np.linspace(0.0, 6.0, 1201), np.geomspace(6.0, 1e4, 400)[1:]])


# --- retardation functions and the Kramers–Kronig relation --------------------------------------------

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


def kramers_kronig(w, re, w_eval, tail_power: float = 3.0, dx: float = 5e-4) -> np.ndarray:
    """A(ω) − A(∞) implied by a damping curve R(ω): (2/π) PV∫₀^∞ R(x)/(x² − ω²) dx, which is Ogilvie's
    −(1/ω)∫K(t) sin ωt dt with K from R by (226). Written as (2/π)∫[R(x) − R(ω)]/(x² − ω²) dx (the PV
    of ∫dx/(x² − ω²) over (0, ∞) is zero), so the integrand is regular; midpoint rule on R interpolated
    linearly (constant below ω_1), R_N (ω_N/x)^p above ω_N up to X = 50 ω_N, the rest in closed form."""
    w_eval = np.atleast_1d(np.asarray(w_eval, dtype=float))
    X = 50.0 * w[-1]
    x_in = np.arange(dx / 2, w[-1], dx)
    x_out = np.geomspace(w[-1], X, 4001)
    xo = 0.5 * (x_out[1:] + x_out[:-1])
    x = np.concatenate([x_in, xo])
    dxs = np.concatenate([np.full(len(x_in), dx), np.diff(x_out)])
    dxs[len(x_in) - 1] = w[-1] - (x_in[-1] - dx / 2)            # the last partial cell
    def ext(y):
        return np.where(y <= w[-1], np.interp(y, w, re), re[-1] * (w[-1] / y) ** tail_power)
    r, r_w = ext(x), ext(w_eval)
    out = np.empty(len(w_eval))
    for k, om in enumerate(w_eval):
        den = x * x - om * om
        f = np.where(np.abs(den) > 1e-14, (r - r_w[k]) / np.where(den == 0.0, 1.0, den), 0.0)
        out[k] = np.sum(f * dxs) - r_w[k] * np.log((X + om) / (X - om)) / (2.0 * om)
    return (2.0 / np.pi) * out


def ogilvie_a_inf(w, a, b) -> tuple[float, np.ndarray]:
    """A(∞) = A(ω) − KK[B](ω) per data frequency (Fossen (2005) eq. (220)); the median over BAND and
    the per-frequency values."""
    est = a - kramers_kronig(w, b, w)
    m = (w >= BAND[0]) & (w <= BAND[1])
    return float(np.median(est[m])), est


# --- rational basis -----------------------------------------------------------------------------------

def _is_real(p) -> bool:
    return abs(p.imag) < 1e-12 * max(1.0, abs(p))


def _basis(s: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Real-parameter partial-fraction basis: one column per real pole, two per conjugate pair."""
    cols, k = [], 0
    while k < len(poles):
        p = poles[k]
        if _is_real(p):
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
        if _is_real(poles[k]):
            r.append(x[m] + 0j)
            k, m = k + 1, m + 1
        else:
            c = x[m] + 1j * x[m + 1]
            r += [c, np.conj(c)]
            k, m = k + 2, m + 2
    return np.array(r)


def _params_from(residues: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Inverse of _residues_from."""
    x, k = [], 0
    while k < len(poles):
        if _is_real(poles[k]):
            x.append(residues[k].real)
            k += 1
        else:
            x += [residues[k].real, residues[k].imag]
            k += 2
    return np.array(x)


def _stack(M: np.ndarray) -> np.ndarray:
    return np.vstack([M.real, M.imag])


def realise(poles, residues):
    """Modal real realisation of Σ r_k/(s − p_k): 1×1 blocks for real poles, [[σ, ω], [−ω, σ]] for
    p = σ ± jω with B = [0, 2]ᵀ and C = [−Im r, Re r] (this block's C(sI − A)⁻¹B = r/(s−p) + r̄/(s−p̄))."""
    n = len(poles)
    A, B, C = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    k = 0
    while k < n:
        p, r = poles[k], residues[k]
        if _is_real(p):
            A[k, k], B[k], C[k] = p.real, 1.0, r.real
            k += 1
        else:
            sg, om = p.real, p.imag
            A[k:k + 2, k:k + 2] = [[sg, om], [-om, sg]]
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


# --- fitting one pair ---------------------------------------------------------------------------------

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


def _sort_pairs(z: np.ndarray) -> np.ndarray:
    real = sorted([p.real for p in z if abs(p.imag) < 1e-9])
    cplx = sorted([p for p in z if p.imag >= 1e-9], key=lambda p: abs(p))
    out = [complex(p, 0.0) for p in real]
    for p in cplx:
        out += [p, np.conj(p)]
    return np.array(out[: len(z)])


def vector_fit(w, h, n: int, iters: int = 10, start=STARTS[0]) -> np.ndarray:
    """Pole relocation of vector fitting for h(jω) ≈ Σ r_k/(s − p_k); unstable poles reflected."""
    s = 1j * w
    poles = _initial_poles(n, *start)
    for _ in range(iters):
        Phi = _basis(s, poles)
        M = np.hstack([Phi, -h[:, None] * Phi])
        x, *_ = np.linalg.lstsq(_stack(M), np.concatenate([h.real, h.imag]), rcond=None)
        # Zeros of σ(s) = 1 + Σ c̃_k φ_k(s) are the new poles: eig(A − b c̃ᵀ) in the real realisation.
        Ar, Br, Cr = realise(poles, _residues_from(x[Phi.shape[1]:], poles))
        z = np.linalg.eigvals(Ar - np.outer(Br, Cr))
        z = np.where(z.real > 0, -z.real + 1j * z.imag, z)
        z = np.where(np.abs(z.real) < 1e-4, -1e-4 + 1j * z.imag, z)
        poles = _sort_pairs(z)
    return poles


def _to_params(poles):
    """Bounded pole parameters: log|p| for a real pole, (log ω_n, ζ) for a pair."""
    x, lo, hi, k = [], [], [], 0
    L0, L1 = np.log(POLE_RANGE[0]), np.log(POLE_RANGE[1])
    while k < len(poles):
        p = poles[k]
        if _is_real(p):
            x.append(np.log(np.clip(-p.real, *POLE_RANGE)))
            lo.append(L0)
            hi.append(L1)
            k += 1
        else:
            x += [np.log(np.clip(abs(p), *POLE_RANGE)), np.clip(-p.real / abs(p), ZETA_MIN, 0.999)]
            lo += [L0, ZETA_MIN]
            hi += [L1, 0.999]
            k += 2
    lo, hi = np.array(lo), np.array(hi)
    return np.clip(np.array(x), lo + 1e-9, hi - 1e-9), (lo, hi)


def _from_params(x, real):
    out, k, m = [], 0, 0
    while k < len(real):
        if real[k]:
            out.append(complex(-np.exp(x[m]), 0.0))
            k, m = k + 1, m + 1
        else:
            wn, z = np.exp(x[m]), x[m + 1]
            p = complex(-z * wn, wn * np.sqrt(1.0 - z * z))
            out += [p, np.conj(p)]
            k, m = k + 2, m + 2
    return np.array(out)


def with_tail(w, a, b, n_tail: int = 12, factor: float = 5.0):
    """The data plus pseudo-data where the data cannot be trusted, a being A − A(∞):
    - below ω_1: B held at B(ω_1) (as the kernels assume) and A − A(∞) = KK[B], the causal value;
    - at ω_1 itself A is replaced by KK[B]: the ShipX added mass at the lowest frequency is about half its
      causal value in every DOF (docs/unified-model.md §4), and fitting it puts a slow pole near ω_1;
    - above ω_N to factor·ω_N: B ~ β/ω³ and A − A(∞) = KK[B] (in heave and pitch the data's own A rises
      above A(∞) near ω_N, which no passive model follows), so the fit invents no resonance there."""
    lo = w[0] * np.array([0.25, 0.5, 0.75])
    hi = np.geomspace(w[-1], factor * w[-1], n_tail + 1)[1:]
    kk = kramers_kronig(w, b, np.concatenate([lo, w[:1], hi]))
    a = np.concatenate([[kk[0]], kk[:3], kk[3:4], a[1:], kk[4:]])
    return (np.concatenate([[0.0], lo, w, hi]), a, np.concatenate([np.full(4, b[0]), b, b[-1] * (w[-1] / hi) ** 3]))


def _asymptote_row(poles) -> np.ndarray:
    """g with g·x = Σ r_k p_k: Re K(jω) → −(Σ r_k p_k)/ω² as ω → ∞ (x the real residue parameters)."""
    g, k = [], 0
    while k < len(poles):
        p = poles[k]
        if _is_real(p):
            g.append(p.real)
            k += 1
        else:
            g += [2.0 * p.real, -2.0 * p.imag]
            k += 2
    return np.array(g)


def _solve(Phi, h, wt, g=None, bound=None):
    """Weighted linear least squares for the residue parameters x. With the asymptote row g
    (g·x = Σ r_k p_k): bound None gives g·x = 0 (Re K decays as 1/ω⁴); a number b gives g·x ≤ b, i.e.
    Re K ≥ −b/ω² at high frequency (one inequality: either inactive, or solved as an equality)."""
    M, y = _stack(Phi * wt[:, None]), np.concatenate([(h * wt).real, (h * wt).imag])
    x, *_ = np.linalg.lstsq(M, y, rcond=None)
    if g is not None and (bound is None or g @ x > bound):
        b = 0.0 if bound is None else bound
        x0 = g * b / (g @ g)
        N = np.linalg.svd(g[None, :])[2][1:].T            # orthonormal basis of {x: g·x = 0}
        z, *_ = np.linalg.lstsq(M @ N, y - M @ x0, rcond=None)
        x = x0 + N @ z
    return x, Phi @ x - h


def _fit_order(we, h, band, base, n, start, c_min=None):
    """Poles and residue parameters for one order and start: vector fitting, then alternately the poles
    by bounded least squares with the row weights fixed and Lawson's reweighting of the band rows
    (weights ∝ |error|, converging to the minimax fit) with the poles fixed. c_min: the high-frequency
    asymptote c = −Σ r_k p_k of Re K ≈ c/ω² held ≥ c_min (a number) or at 0 (None)."""
    from scipy.optimize import least_squares
    poles = vector_fit(we, h, n, start=start)
    real = [_is_real(p) for p in poles]
    x0, bounds = _to_params(poles)
    wt = base.copy()
    nb = band.sum()
    b = None if c_min is None else -c_min

    def solve(Phi, p, wt):
        return _solve(Phi, h, wt, _asymptote_row(p), b)

    for _ in range(3):
        def resid(x, wt=wt):
            p = _from_params(x, real)
            _, e = solve(_basis(1j * we, p), p, wt)
            e = e * wt
            return np.concatenate([e.real, e.imag])
        x0 = least_squares(resid, x0, bounds=bounds, method="trf", max_nfev=40 * (len(x0) + 1)).x
        poles = _from_params(x0, real)
        Phi = _basis(1j * we, poles)
        v = np.where(band, 1.0 / nb, 0.0)
        for _ in range(30):
            wt = np.where(band, np.sqrt(v * nb), base)
            _, e = solve(Phi, poles, wt)
            v = np.where(band, v * np.abs(e), 0.0)
            v = v / v.sum()
    x, _ = solve(_basis(1j * we, poles), poles, wt)
    return poles, x, wt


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


@dataclass
class _Rows:
    """One pair's target rows and their base weights, kept for the passivity correction."""
    we: np.ndarray
    h: np.ndarray
    wt: np.ndarray


def fit_target(w, re, im_a, i: int, j: int, a_inf: float, tol: float = TOL, gain: float = GAIN,
               fast_decay: bool = False):
    """Fit K(jω) = re + jω·im_a (im_a = A − A(∞) or its causal counterpart) for one pair, order 2..7,
    stopping at the first order below tol; a candidate replaces the best one if it is `gain` better.
    The high-frequency asymptote Re K ≈ c/ω², c = −Σ r_k p_k: for a diagonal pair c ≥ C_MIN·B_N ω_N²
    (positive, as the β/ω³ tail it stands for); for a coupling pair with fast_decay c = 0 (Re K ~ 1/ω⁴),
    so above the data the diagonal dominates and Re D_mem stays definite. Returns (PairFit, rows)."""
    we, ae, be = with_tail(w, im_a, re)
    h_full = be + 1j * we * ae
    scale = np.abs(h_full).max() or 1.0
    h = h_full / scale
    data = np.zeros(len(we), dtype=bool)
    data[4:4 + len(w)] = True                     # the rows of the data (the rest is pseudo-data)
    band = data & (we >= BAND[0]) & (we <= BAND[1])
    base = np.where(band, 1.0, np.where(data, W_OUT, W_TAIL))
    target = re + 1j * w * im_a
    c_min = None if fast_decay else C_MIN * re[-1] / scale * w[-1] ** 2
    best = None
    for n in range(2, ORDER_MAX + 1):
        for start in STARTS:
            poles, x, _ = _fit_order(we, h, band, base, n, start, c_min)
            r = _residues_from(x, poles) * scale
            f = PairFit(i, j, poles, r, float(a_inf), 0.0)
            f.err = band_error(w, target, f.response(w))
            if best is None or f.err < best[0].err - gain:
                best = (f, _Rows(we, h_full, np.where(band, 1.0, W_KEEP_OUT)))
        if best[0].err < tol:
            break
    return best


# --- passivity ----------------------------------------------------------------------------------------

def _ldp(E: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Least-distance programming: min ‖y‖ subject to E y ≥ f, by NNLS (Lawson & Hanson 1974, ch. 23)."""
    from scipy.optimize import nnls
    n = E.shape[1]
    G = np.vstack([E.T, f[None, :]])
    u, _ = nnls(G, np.concatenate([np.zeros(n), [1.0]]), maxiter=50 * G.shape[1])
    r = G @ u - np.concatenate([np.zeros(n), [1.0]])
    if abs(r[-1]) < 1e-14:
        raise RuntimeError("passivity constraints infeasible")
    return -r[:n] / r[-1]


def enforce_passivity(fits: dict, rows: dict, dofs: list[int], grid=PASSIVITY_GRID, iters: int = 30) -> int:
    """Make Re D_mem(jω) of the block `dofs` positive semidefinite on `grid` by perturbing the residues
    (poles kept): each pass linearises the smallest eigenvalue at the violating frequencies,
    λ + vᵀ ΔRe D v ≥ ε(ω), and takes the change of the residues that least alters the weighted fit
    rows. fits/rows: {(i, j): ...} for i ≤ j, modified in place. Returns the number of passes used."""
    pairs = [(i, j) for (i, j) in fits if i in dofs and j in dofs]
    idx = {d: k for k, d in enumerate(dofs)}
    diag = np.array([np.abs(rows[(d, d)].h.real).max() for d in dofs])
    s = 1.0 / np.sqrt(diag)                      # congruence scaling: PSD is unchanged, units balanced
    eps = PASSIVE_EPS / (1.0 + (grid / 3.0) ** 2)
    basis = {p: _basis(1j * grid, fits[p].poles).real for p in pairs}
    # The objective: ‖W Φ Δx‖ summed over the pairs, each relative to its own target scale.
    blocks, offs, k = [], {}, 0
    for p in pairs:
        R = rows[p]
        M = _stack(_basis(1j * R.we, fits[p].poles) * R.wt[:, None]) / np.abs(R.h).max()
        blocks.append(M)
        offs[p] = (k, k + M.shape[1])
        k += M.shape[1]
    from scipy.linalg import block_diag
    W = block_diag(*blocks)
    Rm = np.linalg.qr(W, mode="r")
    active = np.zeros(len(grid), dtype=bool)   # frequencies ever violated stay constrained (no ping-pong)
    for it in range(iters):
        ReD = np.zeros((len(grid), len(dofs), len(dofs)))
        for p in pairs:
            a, b = idx[p[0]], idx[p[1]]
            val = basis[p] @ _params_from(fits[p].residues, fits[p].poles) * s[a] * s[b]
            ReD[:, a, b] = val
            ReD[:, b, a] = val
        lam, vec = np.linalg.eigh(ReD)
        if (lam[:, 0] >= eps).all():
            return it
        active |= lam[:, 0] < eps
        bad = np.flatnonzero(active)
        G = np.zeros((len(bad), k))
        for p in pairs:
            a, b = idx[p[0]], idx[p[1]]
            c = (1.0 if a == b else 2.0) * vec[bad, a, 0] * vec[bad, b, 0] * s[a] * s[b]
            G[:, offs[p][0]:offs[p][1]] = c[:, None] * basis[p][bad]
        # Aim a little above the margin so the linearisation does not stall just below it.
        y = _ldp(np.linalg.solve(Rm.T, G.T).T, 2.0 * eps[bad] - lam[bad, 0])
        dx = np.linalg.solve(Rm, y)
        for p in pairs:
            x = _params_from(fits[p].residues, fits[p].poles) + dx[offs[p][0]:offs[p][1]]
            fits[p].residues = _residues_from(x, fits[p].poles)
    raise RuntimeError(f"passivity not reached in {iters} passes for DOFs {[d + 1 for d in dofs]}")


# --- all pairs, all speeds ----------------------------------------------------------------------------

def pair_mask(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Pairs with data: nonzero somewhere in frequency."""
    return (np.abs(A).max(axis=0) > 0) | (np.abs(B).max(axis=0) > 0)


def coupled_blocks(mask: np.ndarray) -> list[list[int]]:
    """DOF groups connected by nonzero pairs (for the ShipX data: {1}, {2, 4, 6}, {3, 5})."""
    seen, out = set(), []
    for d in range(6):
        if d in seen or not mask[d, d]:
            continue
        grp, stack = [], [d]
        while stack:
            e = stack.pop()
            if e in seen:
                continue
            seen.add(e)
            grp.append(e)
            stack += [f for f in range(6) if mask[e, f] and f not in seen]
        out.append(sorted(grp))
    return out


def n_tilde(A, B, U: float):
    """Ñ = B + U A L*, J* = I (Fossen (2005) eqs. (87), (108)): column 6 gains U A_·2, column 5 −U A_·3."""
    N = np.array(B, dtype=float)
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


def identify_zero_speed(w, A, B, log=print) -> MemoryModel:
    """U = 0: A(∞) by Ogilvie, fit of each pair i ≤ j (mirrored to (j, i)), passivity per block. If the
    passivity correction costs a block more than RETRY of band error, the block is refitted with the best
    of every order and start (more poles leave the correction more room) and the better result kept."""
    mask = pair_mask(A, B)
    a_inf = np.zeros((6, 6))
    for i, j in zip(*np.nonzero(mask)):
        a_inf[i, j] = ogilvie_a_inf(w, A[:, i, j], B[:, i, j])[0] if i <= j else 0.0
    a_inf = np.triu(a_inf) + np.triu(a_inf, 1).T

    def target(i, j):
        return B[:, i, j] + 1j * w * (A[:, i, j] - a_inf[i, j])

    def fit_block(dofs, tol, gain):
        fits, rows = {}, {}
        for i in dofs:
            for j in dofs:
                if i <= j and mask[i, j]:
                    fits[(i, j)], rows[(i, j)] = fit_target(w, B[:, i, j], A[:, i, j] - a_inf[i, j], i, j,
                                                            a_inf[i, j], tol, gain, fast_decay=i != j)
        passes = enforce_passivity(fits, rows, dofs)
        for (i, j), f in fits.items():
            f.err = band_error(w, target(i, j), f.response(w))
        return fits, passes

    out = []
    for dofs in coupled_blocks(mask):
        fits, passes = fit_block(dofs, TOL, GAIN)
        worst = max(f.err for f in fits.values())
        log(f"  DOFs {[d + 1 for d in dofs]}: {passes} passivity passes, worst band error {100 * worst:.2f} %")
        if worst > RETRY:
            fits2, passes = fit_block(dofs, 0.0, 0.0)
            worst2 = max(f.err for f in fits2.values())
            log(f"  DOFs {[d + 1 for d in dofs]} refitted at every order: {passes} passes, {100 * worst2:.2f} %")
            fits = fits2 if worst2 < worst else fits
        for (i, j), f in fits.items():
            out.append(f)
            if i != j:
                out.append(PairFit(j, i, f.poles, f.residues, f.a_inf, f.err))
    return MemoryModel(a_inf, sorted(out, key=lambda f: (f.i, f.j)))


def forward_speed_target(w, A, B, U: float, a_inf: np.ndarray):
    """R = Ñ(ω) − Ñ(∞) and its causal counterpart KK[R] (the A − A(∞) of the kernel (110)), (nf, 6, 6).
    The tails: B-part ~ω⁻³, U(A − A(∞))-part ~ω⁻²."""
    Rb = n_tilde(np.zeros_like(A), B, U)                        # B
    Ra = n_tilde(A - a_inf[None], np.zeros_like(B), U)          # U (A − A(∞)) L*
    kk = np.zeros_like(Rb)
    for i in range(6):
        for j in range(6):
            if np.abs(Rb[:, i, j]).max() > 0:
                kk[:, i, j] += kramers_kronig(w, Rb[:, i, j], w, 3.0)
            if np.abs(Ra[:, i, j]).max() > 0:
                kk[:, i, j] += kramers_kronig(w, Ra[:, i, j], w, 2.0)
    return Rb + Ra, kk


def identify_forward_speed(w, A, B, U: float, a_inf: np.ndarray) -> MemoryModel:
    """U > 0: every pair fitted to the causal completion of Ñ − Ñ(∞); A(∞) from the zero-speed pass."""
    R, kk = forward_speed_target(w, A, B, U, a_inf)
    fits = []
    for i in range(6):
        for j in range(6):
            if np.abs(R[:, i, j]).max() > 0:
                fits.append(fit_target(w, R[:, i, j], kk[:, i, j], i, j, a_inf[i, j])[0])
    return MemoryModel(np.array(a_inf), fits)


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
            a_inf = float(extra["a_inf"][speed][int(i), int(j)])
            fits.append(PairFit(int(i), int(j), p[k:k + n], r[k:k + n], a_inf, float(err)))
        k += n
    return MemoryModel(np.asarray(extra["a_inf"][speed]), fits)


def mss_errors(path, w, A, B):
    """Band error of the MSS fits (…ABC.mat) against the same target with MSS's own A(∞), (6, 6), NaN
    where MSS has no model; and MSS's A(∞)."""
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
    if d.velocities[0] != 0.0:
        raise SystemExit("velocities: the first speed must be 0 (A(∞) comes from the zero-speed data)")
    models = []
    for v, U in enumerate(d.velocities):
        if v == 0:
            m = identify_zero_speed(d.freqs, d.A[0], d.B[0])
        else:
            m = identify_forward_speed(d.freqs, d.A[v], d.B[v], float(U), models[0].a_inf)
        models.append(m)
        print(f"U = {U:6.3f} m/s: {len(m.fits)} pairs, {sum(len(f.poles) for f in m.fits)} states, "
              f"worst band error {100 * max(f.err for f in m.fits):.2f} %", flush=True)
    d.extra.update(to_arrays(models))
    mss = Path(args.mss) if args.mss else Path(args.mat).with_name(Path(args.mat).stem + "ABC.mat")
    if mss.exists():
        err, ma = mss_errors(mss, d.freqs, d.A[0], d.B[0])
        d.extra["mss_err"], d.extra["mss_a_inf"] = err, ma
        print("pair  ours%   MSS%   A(∞) ours / MSS")
        for f in models[0].fits:
            if f.i <= f.j:
                print(f"{f.i + 1}{f.j + 1}   {100 * f.err:6.2f} {100 * err[f.i, f.j]:6.2f}   "
                      f"{f.a_inf / ma[f.i, f.j]:6.3f}  (n={len(f.poles)})")
    d.save(args.out)
    print(f"wrote {args.out} ({Path(args.out).stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
