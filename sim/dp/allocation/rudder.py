"""Rudder-assisted force allocation (Lindegaard 2003, Sec. 7.3; docs/theory/allocation.md §3).

`SectorAllocator` is the analytic algorithm for one sector-constrained unit k: pseudo-inverse,
feasibility test in the translated B-frame, null-space step to the cheaper boundary ray, equicost
line and continuity restoring (m ≥ 2 only). `RudderAllocator` runs it twice for Cybership II,
once per rudder with the other locked at δ = 0, and keeps the smaller ‖u‖ (Sec. 7.4.2).

The 2-D geometry is the compiled kernel sim/kernels/allocation.py: a handful of operations per
call (no iterations, Sec. 7.3.2).
"""
from __future__ import annotations

import math

import numpy as np

from sim.dp.allocation.base import Allocator
from sim.kernels import allocation as ka

_WEIGHING = {"sat": 0, "tanh": 1, "erf": 2}     # f of (7.50), codes of sim/kernels/allocation.py


def sector_bounds(alpha_max: float, side: str, mode: str) -> tuple[float, float]:
    """[θ_lo, θ_hi] of the force sector in the B-frame (Sec. 7.3.3): inward port [−α, 0], stbd [0, α]."""
    if mode == "symmetric":
        return -alpha_max, alpha_max
    return (-alpha_max, 0.0) if side == "port" else (0.0, alpha_max)


class SectorAllocator:
    """One sector-constrained unit k with columns k_cols of B (Sec. 7.3.6; the steps of
    docs/theory/allocation.md §3, whose errata docs/theory/errata.md lists).

    D^b = {p : θ_lo ≤ atan2(p_y, p_x) ≤ θ_hi} ∪ {p : p_y = 0, p_x ≤ 0},  p = u_k − r°.
    """

    def __init__(self, B: np.ndarray, k_cols: tuple[int, int], theta_lo: float, theta_hi: float,
                 r0: tuple[float, float], gamma_r: float = 0.3, weighing: str = "sat"):
        A = np.asarray(B, dtype=float)                         # A = B F_u with F_u = I (7.13)
        self.n = A.shape[1]
        self.k_cols = k_cols
        self.Ap = np.linalg.pinv(A)                            # A⁺ (7.18)
        _, sv, vt = np.linalg.svd(A)
        rank = int(np.sum(sv > 1e-12 * sv[0]))
        self.N = vt[rank:].T                                   # orthonormal basis of null(A)
        self.m = self.N.shape[1]
        P = self.N[list(k_cols), :]                            # Π_k N, 2×m
        winv = P @ P.T                                         # W_k⁻¹ (7.27), with Π_kᵀ (erratum)
        self.winv = (float(winv[0, 0]), float(winv[0, 1]), float(winv[1, 1]))
        self.G = self.N @ np.linalg.pinv(P)                    # N (Π_k N)⁺ of (7.32), n×2
        self.c_eps = 1e-12 * max(float(np.trace(winv)), 1e-300)
        self.lo, self.hi = theta_lo, theta_hi
        self.a_lo = (math.cos(theta_lo), math.sin(theta_lo))
        self.a_hi = (math.cos(theta_hi), math.sin(theta_hi))
        self.r0 = (float(r0[0]), float(r0[1]))
        self.gamma_r = gamma_r
        self.kind = _WEIGHING[weighing]
        self.f_end = ka.weighing(self.kind, 1.0 / gamma_r)      # rescale so f(1/γ_r) = 1 (Fig. 7.9 erratum)
        # kernel arguments, contiguous float arrays
        self.kernel_args = (np.ascontiguousarray(self.Ap), np.ascontiguousarray(self.G),
                            np.array(k_cols, dtype=np.int64), np.array(self.r0), np.array([theta_lo, theta_hi]),
                            np.array(self.a_lo), np.array(self.a_hi), np.array(self.winv), self.c_eps, self.m,
                            float(gamma_r), self.kind, self.f_end)
        self.gamma = None                                      # γ and f of the last call, for the tests
        self.weight = None

    def f(self, s: float) -> float:
        """The continuity weight f(s) (7.50), rescaled."""
        return ka.continuity_weight(self.kind, self.f_end, s)

    def contains(self, px: float, py: float) -> bool:
        th = math.atan2(py, px)
        return self.lo <= th <= self.hi or (py == 0.0 and px <= 0.0)

    def allocate(self, tau) -> np.ndarray:
        """u for τ (the geometry is sim/kernels/allocation.py)."""
        u, gamma, weight = ka.sector_allocate(np.asarray(tau, dtype=float), *self.kernel_args)
        self.gamma = None if math.isnan(gamma) else gamma
        self.weight = None if math.isnan(weight) else weight
        return u

    def _equicost(self, px, py, a1, a2):
        """Unit e_l of the equicost line inside the wedge (7.42)-(7.44), robust form of step 5."""
        ok, ex, ey = ka.equicost(px, py, a1[0], a1[1], a2[0], a2[1], np.array(self.winv), self.c_eps)
        return (ex, ey) if ok else None


class RudderAllocator(Allocator):
    """Cybership II: two candidates, one rudder free and the other at δ = 0, min ‖u‖₂ (Sec. 7.4.2)."""
    method = "rudder"
    # Columns of u = [u1x, u1y, u2x, u2y, u3] each candidate keeps, and its unit's (x, y) among them.
    CANDIDATES = (("port", (0, 1, 2, 4), (0, 1)), ("starboard", (0, 2, 3, 4), (1, 2)))

    def _rebuild(self) -> None:
        p = self.params
        r0 = (p.r0_x, 0.0)
        self.candidates = []
        for side, cols, k_cols in self.CANDIDATES:
            lo, hi = sector_bounds(self.alpha_max, side, p.sector)
            sub = SectorAllocator(self.B[:, cols], k_cols, lo, hi, r0, p.gamma_r, p.weighing)
            self.candidates.append((cols, sub))
        self.choice = None                                     # "port" | "starboard" of the last call

    def allocate_forces(self, tau: np.ndarray) -> np.ndarray:
        (_, a), (_, b) = self.candidates
        pa, pb = a.kernel_args, b.kernel_args
        # (Ap, G, k_cols, r0, sector, a_lo, a_hi, winv, c_eps, m, γ_r, kind, f_end) of each candidate
        u, choice, _, _ = ka.rudder_allocate(np.asarray(tau, dtype=float), pa[0], pa[1], pa[2], pb[0], pb[1], pb[2],
                                             pa[3], pa[4], pb[4], pa[5], pa[6], pb[5], pb[6], pa[7], pb[7],
                                             pa[8], pb[8], pa[9], pb[9], pa[10], pa[11], pa[12])
        self.choice = ("port", "starboard")[choice]
        return u
