"""Analysis of the sampled DP loop (docs/theory/controller.md §5; Lindegaard 2003, §5.3-§5.4, §6, §7):
the closed-loop matrix A_c (5.50), the sampled loop, the frozen-rate bound on r, the 1-DOF surge loop of
Sec. 6.2 and its H∞/H2 norms. The controller calls validate_gains before it takes new gains."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from sim.frames import S

if TYPE_CHECKING:
    from sim.dp.control import GainMatrices

PI_SURGE_SWAY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])   # Π (5.52): surge and sway accelerations


def closed_loop_matrix(K: GainMatrices, M: np.ndarray, D: np.ndarray, afb: bool = True) -> np.ndarray:
    """A_c of (5.50) on x_e = [ξ; η_e; ν_e; a_f] (ψ = 0); (5.21) when afb is False."""
    Mi = np.linalg.inv(M)
    Z, I3 = np.zeros((3, 3)), np.eye(3)
    top = [np.hstack([Z, I3, Z]), np.hstack([Z, Z, I3]), np.hstack([-Mi @ K.Ki, -Mi @ K.Kp, -Mi @ (D + K.Kd)])]
    if not afb:
        return np.vstack(top)
    Bm = (1.0 / K.t_f) * PI_SURGE_SWAY @ Mi                         # B_M = B_f Π M⁻¹
    rows = [np.hstack([top[0], np.zeros((3, 2))]), np.hstack([top[1], np.zeros((3, 2))]),
            np.hstack([top[2], -Mi @ K.Ka]),
            np.hstack([-Bm @ K.Ki, -Bm @ K.Kp, -Bm @ (D + K.Kd), -np.eye(2) / K.t_f - Bm @ K.Ka])]
    return np.vstack(rows)


def discrete_loop_matrix(K: GainMatrices, M: np.ndarray, D: np.ndarray, h: float) -> np.ndarray:
    """Sampled loop at period h (docs/theory/controller.md §5): ZOH plant, measured ν̇,
    one-sample compute delay, exact filter update α = e^{−h/T_f}. State [η, ν, ξ, a_f, u]."""
    Mi = np.linalg.inv(M)
    Ac = np.zeros((6, 6))
    Ac[:3, 3:] = np.eye(3)
    Ac[3:, 3:] = -Mi @ D
    Bc = np.vstack([np.zeros((3, 3)), Mi])
    E = expm(np.block([[Ac, Bc], [np.zeros((3, 9))]]) * h)
    Ad, Bd = E[:6, :6], E[:6, 6:]
    a = math.exp(-h / K.t_f)
    n = 6 + 3 + 2 + 3
    F = np.zeros((n, n))
    F[:6, :6] = Ad
    F[:6, 11:] = Bd
    F[6:9, 6:9] = np.eye(3)
    F[6:9, 0:3] = h * np.eye(3)
    P = PI_SURGE_SWAY
    F[9:11, 9:11] = a * np.eye(2)
    F[9:11, 3:6] = (1 - a) * P @ (-Mi @ D)
    F[9:11, 11:] = (1 - a) * P @ Mi
    F[11:, 0:3] = -K.Kp
    F[11:, 3:6] = -K.Kd
    F[11:, 6:9] = -K.Ki
    F[11:, 9:11] = -K.Ka
    return F


def rotation_generator(n_a: int = 2, afb: bool = True) -> np.ndarray:
    """S_T = Diag(Sᵀ, Sᵀ, 0, 0) of (5.25)."""
    n = 9 + (n_a if afb else 0)
    St = np.zeros((n, n))
    St[0:3, 0:3] = S.T
    St[3:6, 3:6] = S.T
    return St


def active_states(K: GainMatrices, afb: bool = True) -> np.ndarray:
    """Indices of x_e without the frozen integrators (K_i,jj = 0 freezes ξ_j, §6)."""
    keep = [j for j in range(3) if K.Ki[j, j] > 0] + list(range(3, 9 + (2 if afb else 0)))
    return np.array(keep, dtype=int)


def r_max_frozen(A: np.ndarray, St: np.ndarray, r_hi: float = 100.0) -> float:
    """Largest r [rad/s] with A + r' S_T Hurwitz for every frozen |r'| ≤ r (bisection on a grid).

    A necessary condition only: Corollary 5.1's LMI certificate (which allows fast-varying r) is
    smaller or equal; no SDP solver is installed, so this is what the console shows."""
    def ok(r):
        return all(np.linalg.eigvals(A + s * St).real.max() < 0 for s in np.linspace(-r, r, 9))
    if ok(r_hi):
        return r_hi
    lo, hi = 0.0, r_hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def validate_gains(K: GainMatrices, M: np.ndarray, D: np.ndarray, h: float) -> dict:
    """Validation order (docs/theory/controller.md §5): (1) A_c Hurwitz, (2) discrete spectral radius < 1 at
    the actual rate, (3) soft warning on T_f, (4) r_max (simple Lyapunov bound). Raises ValueError
    on (1) or (2)."""
    keep = active_states(K)
    A = closed_loop_matrix(K, M, D)[np.ix_(keep, keep)]
    ev = np.linalg.eigvals(A)
    if ev.real.max() >= 0.0:
        raise ValueError(f"controller gains: closed loop A_c not Hurwitz (max Re λ = {ev.real.max():.3g} 1/s)")
    keep_d = np.r_[np.arange(6), 6 + np.flatnonzero(np.diag(K.Ki) > 0), np.arange(9, 14)]
    F = discrete_loop_matrix(K, M, D, h)[np.ix_(keep_d, keep_d)]
    rho = float(np.abs(np.linalg.eigvals(F)).max())
    if rho >= 1.0:
        raise ValueError(f"controller gains: sampled loop unstable at h = {h:g} s (spectral radius {rho:.4f} ≥ 1); "
                         "lower γ, raise t_f or the control rate")
    warnings = []
    tf_lim = 0.1 * min(M[0, 0] / D[0, 0], M[1, 1] / D[1, 1])
    if K.t_f > tf_lim and np.any(K.Ka):
        warnings.append(f"t_f = {K.t_f:g} s exceeds 0.1·min(m/d) = {tf_lim:.2f} s (5.54)")
    St = rotation_generator()[np.ix_(keep, keep)]
    r_max = r_max_frozen(A, St)
    return {"hurwitz": True, "max_real": float(ev.real.max()), "spectral_radius": rho, "h": h,
            "warnings": warnings, "r_max_frozen_deg_s": math.degrees(r_max)}


def surge_loop(K: GainMatrices, m: float, d: float):
    """1-DOF surge with ideal states (thesis Sec. 6.2; docs/theory/controller.md §5): states [ξ, x, v, a_f], input w1.

    ẋ = v, m v̇ = −d v + τ + w1, ȧ_f = (v̇ − a_f)/T_f, τ = −K_i ξ − K_p x − K_d v − K_a a_f.
    Returns (A, B, Cx, Ctau)."""
    ki, kp, kd, ka, tf = K.Ki[0, 0], K.Kp[0, 0], K.Kd[0, 0], K.Ka[0, 0], K.t_f
    ctau = np.array([-ki, -kp, -kd, -ka])
    # v̇ = (−d v + τ + w)/m
    vdot = (ctau + np.array([0, 0, -d, 0])) / m
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], vdot, (vdot - np.array([0, 0, 0, 1])) / tf])
    B = np.array([0, 0, 1 / m, 1 / (m * tf)])
    return A, B, np.array([0, 1.0, 0, 0]), ctau


def freq_response(A, B, C, w) -> np.ndarray:
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(1j * wi * np.eye(n) - A, B) for wi in np.atleast_1d(w)])


def h_inf(A, B, C) -> float:
    """Peak gain over frequency: log grid, then a bounded refinement around the peak."""
    from scipy.optimize import minimize_scalar
    w = np.logspace(-5, 3, 2000)
    mag = np.abs(freq_response(A, B, C, w))
    i = int(mag.argmax())
    lo, hi = math.log10(w[max(i - 1, 0)]), math.log10(w[min(i + 1, len(w) - 1)])
    res = minimize_scalar(lambda lw: -abs(freq_response(A, B, C, 10 ** lw)[0]), bounds=(lo, hi), method="bounded")
    return float(max(mag.max(), -res.fun))


def h_2(A, B, C) -> float:
    """H2 norm (= energy-to-peak gain for SISO): √(C P Cᵀ), A P + P Aᵀ + B Bᵀ = 0."""
    P = solve_continuous_lyapunov(A, -np.outer(B, B))
    return float(math.sqrt(C @ P @ C))


