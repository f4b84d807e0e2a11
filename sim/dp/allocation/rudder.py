"""Rudder-assisted force allocation (Lindegaard 2003, Sec. 7.3; docs/theory/allocation.md §3).

`SectorAllocator` is the analytic algorithm for one sector-constrained unit k: pseudo-inverse,
feasibility test in the translated B-frame, null-space step to the cheaper boundary ray, equicost
line and continuity restoring (m ≥ 2 only). `RudderAllocator` runs it twice for Cybership II,
once per rudder with the other locked at δ = 0, and keeps the smaller ‖u‖ (Sec. 7.4.2).

The 2-D geometry is plain-float arithmetic: it is a handful of operations per call (no iterations,
Sec. 7.3.2).
"""
from __future__ import annotations

import math

import numpy as np

from sim.dp.allocation.base import Allocator

_WEIGHING = {"sat": lambda s: min(s, 1.0),
             "tanh": lambda s: math.tanh(2.0 * s),
             "erf": lambda s: math.erf(2.0 * s)}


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
        self._ap = tuple(tuple(float(v) for v in row) for row in self.Ap)   # plain-float copies
        self._g = tuple((float(a), float(b)) for a, b in self.G)
        self.c_eps = 1e-12 * max(float(np.trace(winv)), 1e-300)
        self.lo, self.hi = theta_lo, theta_hi
        self.a_lo = (math.cos(theta_lo), math.sin(theta_lo))
        self.a_hi = (math.cos(theta_hi), math.sin(theta_hi))
        self.r0 = (float(r0[0]), float(r0[1]))
        self.gamma_r = gamma_r
        f = _WEIGHING[weighing]
        f_end = f(1.0 / gamma_r)                               # rescale so f(1/γ_r) = 1 (Fig. 7.9 erratum)
        self.f = lambda s: min(f(s) / f_end, 1.0)
        self.gamma = None                                      # γ and f of the last call, for the tests
        self.weight = None

    def contains(self, px: float, py: float) -> bool:
        th = math.atan2(py, px)
        return self.lo <= th <= self.hi or (py == 0.0 and px <= 0.0)

    def allocate(self, tau) -> np.ndarray:
        return np.array(self.allocate_list(*(float(t) for t in tau)))

    def allocate_list(self, tx: float, ty: float, tn: float) -> list[float]:
        """u for τ = (tx, ty, tn), as a list of n floats."""
        us = [a * tx + b * ty + c * tn for a, b, c in self._ap]   # step 1 (7.19)
        kx, ky = self.k_cols
        px = us[kx] - self.r0[0]                               # B-frame, p = u*_k − Π_kᵀr° (erratum)
        py = us[ky] - self.r0[1]
        self.gamma = self.weight = None
        if self.contains(px, py):                              # step 2
            return us
        # Infeasible wedge: sector edge a1 on p's side, and the negative x-axis a2.
        a1 = self.a_hi if math.atan2(py, px) > self.hi else self.a_lo
        a2 = (-1.0, 0.0)
        w11, w12, w22 = self.winv
        land_eps = 1e-12 * (abs(px) + abs(py))
        best = None                                            # (J, dpx, dpy)
        for ax, ay in (a1, a2):                                # step 4: (7.31)/(7.35), J (7.41)
            nx, ny = -ay, ax
            wx, wy = w11 * nx + w12 * ny, w12 * nx + w22 * ny
            c = nx * wx + ny * wy
            if c <= self.c_eps:                                # null space parallel to the ray
                continue
            npr = nx * px + ny * py
            s = npr / c
            dpx, dpy = -wx * s, -wy * s
            if ax * (px + dpx) + ay * (py + dpy) >= -land_eps and (best is None or npr * s < best[0]):
                best = (npr * s, dpx, dpy, ay == 0.0)
        on_axis = False
        if best is None:                                       # apex, always feasible (step 8)
            dx, dy = -px, -py
        else:
            _, dx, dy, on_axis = best
            if self.m >= 2 and abs(a1[1]) > 1e-15:             # steps 5-6 (collinear wedge: one line)
                dx, dy = self._restore_continuity(px, py, dx, dy, a1, a2)
        u = [u + g0 * dx + g1 * dy for u, (g0, g1) in zip(us, self._g)]   # step 8: u = u* + G Δp
        if on_axis:                        # landed on the x-axis: p_y = 0 exactly, not ±1e-19
            u[ky] = self.r0[1]
        return u

    def _equicost(self, px, py, a1, a2):
        """Unit e_l of the equicost line inside the wedge (7.42)-(7.44), robust form of step 5."""
        w11, w12, w22 = self.winv
        ns = []
        for ax, ay in (a1, a2):
            nx, ny = -ay, ax
            if nx * px + ny * py < 0.0:
                nx, ny = -nx, -ny
            c = nx * (w11 * nx + w12 * ny) + ny * (w12 * nx + w22 * ny)
            if c <= self.c_eps:
                return None
            ns.append((nx, ny, math.sqrt(c)))
        (n1x, n1y, s1), (n2x, n2y, s2) = ns
        gx, gy = n1x / s1 - n2x / s2, n1y / s1 - n2y / s2
        ng = math.hypot(gx, gy)
        if ng == 0.0:
            return None
        ex, ey = -gy / ng, gx / ng
        if n1x * ex + n1y * ey < 0.0:
            ex, ey = -ex, -ey
        return ex, ey

    def _restore_continuity(self, px, py, dx, dy, a1, a2):
        """Δp = (f(γ/γ_r) − 1) p + f(γ/γ_r) δp (7.45)-(7.50); falls back to δp when degenerate."""
        el = self._equicost(px, py, a1, a2)
        ndp = math.hypot(dx, dy)
        if el is None or ndp == 0.0:
            return dx, dy
        ex, ey = el
        edx, edy = dx / ndp, dy / ndp                          # e_δ (7.45)
        det = ex * edy - ey * edx
        if abs(det) < 1e-12:
            return dx, dy
        c1 = (px * edy - py * edx) / det                       # [c1, c2] = [e_l | e_δ]⁻¹ p (7.46)
        c2 = (ex * py - ey * px) / det
        nb = math.hypot(px + dx - c1 * ex, py + dy - c1 * ey)  # b (7.48)
        if nb == 0.0:
            return dx, dy
        gamma = c2 / nb                                        # (7.49)
        s = self.f(max(gamma, 0.0) / self.gamma_r)
        self.gamma, self.weight = gamma, s
        return (s - 1.0) * px + s * dx, (s - 1.0) * py + s * dy


class RudderAllocator(Allocator):
    """Cybership II: two candidates, one rudder free and the other at δ = 0, min ‖u‖₂ (Sec. 7.4.2)."""
    method = "rudder"
    # Columns of u = [u1x, u1y, u2x, u2y, u3] each candidate keeps, and its unit's (x, y) among them.
    CANDIDATES = (("port", (0, 1, 2, 4), (0, 1)), ("starboard", (0, 2, 3, 4), (1, 2)))

    def _rebuild(self) -> None:
        p = self.params
        r0 = (p.r0_x, 0.0)
        self.candidates = []
        self.reduced = not all(self.available)
        for k, (side, cols, k_cols) in enumerate(self.CANDIDATES):
            if self.reduced:
                # a thruster out: its columns go; a tripped main unit has no rudder force either (no slipstream)
                if not self.available[k]:
                    continue
                unit = (2 * k, 2 * k + 1)
                cols = tuple(c for c in range(5) if c in unit or (c not in (1, 3) and self._up(c)))
                k_cols = (cols.index(unit[0]), cols.index(unit[1]))
            # a thruster out: the free rudder may give lift to either side, or three axes could not be held
            # with the two left whenever the lateral force needed points outward (the QP keeps its sectors: it
            # uses both rudders at once)
            sector = "symmetric" if self.reduced else p.sector
            lo, hi = sector_bounds(self.alpha_max, side, sector)
            sub = SectorAllocator(self.B[:, cols], k_cols, lo, hi, r0, p.gamma_r, p.weighing)
            self.candidates.append((cols, sub))
        # and both rudders at δ = 0 (the pseudo-inverse on the shaft columns left, least squares): always
        # attainable, the answer when a free unit's force would leave its sector (no null space is left to
        # move it back with three columns)
        self.fallback = [c for c in (0, 2, 4) if self._up(c)] if self.reduced else []
        self.fallback_pinv = np.linalg.pinv(self.B[:, self.fallback]) if self.fallback else None
        self.choice = None                                     # "port" | "starboard" of the last call

    def _up(self, col: int) -> bool:
        return self.available[(0, 0, 1, 1, 2)[col]]

    def _allocate_reduced(self, tau: np.ndarray) -> np.ndarray:
        """With a thruster out: the candidates left whose free unit stays in its sector, and the rudders-at-zero
        least-squares answer. One that gives τ exactly beats one that does not; then the smaller ‖u‖ wins."""
        best = None
        sides = [side for k, (side, _, _) in enumerate(self.CANDIDATES) if self.available[k]]
        tol = 1e-9 * (1.0 + float(np.abs(tau).max()))
        options = []
        for (cols, sub), side in zip(self.candidates, sides):
            u = sub.allocate_list(float(tau[0]), float(tau[1]), float(tau[2]))
            kx, ky = sub.k_cols
            if sub.contains(u[kx] - sub.r0[0], u[ky] - sub.r0[1]):
                options.append((cols, u, side))
        if self.fallback_pinv is not None:
            options.append((self.fallback, (self.fallback_pinv @ tau).tolist(), "none"))
        for cols, u, side in options:
            miss = float(np.abs(self.B[:, list(cols)] @ np.array(u) - tau).max()) > tol
            key = (miss, sum(v * v for v in u))
            if best is None or key < best[0]:
                best = (key, cols, u, side)
        out = np.zeros(5)
        if best is None:
            self.choice = None
            return out
        _, cols, u, self.choice = best
        out[list(cols)] = u
        return out

    def allocate_forces(self, tau: np.ndarray) -> np.ndarray:
        if self.reduced:
            return self._allocate_reduced(tau)
        tx, ty, tn = tau.tolist() if isinstance(tau, np.ndarray) else map(float, tau)   # floats once
        u1 = self.candidates[0][1].allocate_list(tx, ty, tn)   # [u1x, u1y, u2x, u3], δ2 = 0
        u2 = self.candidates[1][1].allocate_list(tx, ty, tn)   # [u1x, u2x, u2y, u3], δ1 = 0
        # The locked unit's lateral force is 0, so these are the 5-vector norms; ties keep u1. Summed left to
        # right as sum() does (0 + a² is a²), without a generator.
        if (u1[0] * u1[0] + u1[1] * u1[1] + u1[2] * u1[2] + u1[3] * u1[3]
                <= u2[0] * u2[0] + u2[1] * u2[1] + u2[2] * u2[2] + u2[3] * u2[3]):
            self.choice = "port"
            return np.array((u1[0], u1[1], u1[2], 0.0, u1[3]))
        self.choice = "starboard"
        return np.array((u2[0], 0.0, u2[1], u2[2], u2[3]))
