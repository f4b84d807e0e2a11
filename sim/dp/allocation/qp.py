"""Constrained allocation as small QPs on DAQP (MIT): the reference the rudder method is judged by.

Decision variables u = [u1x, u1y, u2x, u2y, u3] [N] (and a τ slack s when τ is not attainable):

    min  uᵀ W u (+ ρ ‖s‖²)   s.t.  B u (+ s) = τ,   u_k ∈ piece of D_k,   bounds (and rate limits)

A propeller-rudder unit's attainable set is not convex: a forward sector (apex at r°, as the
rudder method's D_k, docs/theory/allocation.md §3) plus the whole x-axis (δ = 0, ahead or astern).
Each is convex, so one QP is solved per combination of pieces (4, or 1 at α_max = 0) and the
cheapest is kept. The sector piece is inscribed in the true attainable set: its angle is capped at
the force direction reachable with δ_max at ω → 0 (where it is smallest, see
docs/theory/vessel-and-environment.md §2.2) and its outer edge is a set of chords of the
ω = ω_max boundary, pushed inward until the boundary lies outside them.

W: "power" weights each force by its power per N^1.5, (c_i/c_main)(k_Tp,main/k_Tp,i)^1.5, since
P = c|ω|³ = c (T/k_Tp)^1.5 (Sec. 7.4.2; c = 2π K_Q ρ d⁵);
"norm" is the thesis' ‖u‖² (F_u = I).
"""
from __future__ import annotations

import itertools
import math

import daqp
import numpy as np

from sim.dp.allocation.base import Allocator
from sim.dp.allocation.inverse import main_forces
from sim.dp.allocation.rudder import sector_bounds
from sim.plant.actuators import power_coefficients

INF = 1e30
EQ, INEQ = 5, 0
UNIT_COLS = ((0, 1), (2, 3))   # (x, y) columns of the port and starboard units in u


def reachable_angle(model, delta: float) -> float:
    """Force direction β = atan2(F_y, F_x) at rudder angle δ in the limit ω → 0 (smallest over ω)."""
    cl = (model.l1 + model.l2 * abs(delta)) * delta
    cd = model.d1 * abs(delta) + model.d2 * delta * delta
    return math.atan2(cl, 1.0 - cd)


def boundary_chords(model, segments: int, sign: float) -> list[tuple[float, float, float]]:
    """Half-planes n·u ≤ d inside the ω_max boundary curve δ ∈ [0, ±δ_max] of one rudder unit."""
    w = model.omega_max[0]
    knots = np.linspace(0.0, model.delta_max, segments + 1) * sign
    rows = []
    for d0, d1 in zip(knots[:-1], knots[1:]):
        q0, q1 = np.array(main_forces(model, w, d0)), np.array(main_forces(model, w, d1))
        t = q1 - q0
        n = np.array([t[1], -t[0]]) / np.hypot(*t)
        if n @ q0 < 0.0:                                        # outward: away from the origin
            n = -n
        dense = np.array([main_forces(model, w, d) for d in np.linspace(d0, d1, 41)])
        d = min(float(n @ q0), float((dense @ n).min()))        # curve outside the chord
        rows.append((float(n[0]), float(n[1]), d * (1.0 - 1e-9)))
    return rows


class QPAllocator(Allocator):
    method = "qp"

    def _rebuild(self) -> None:
        m, p = self.model, self.params
        k_bow = m.bow_tp
        c = power_coefficients(self.vessel)           # P = c |n|³ = c (T/k_T)^1.5: power per N^1.5
        w_bow = (c[2] / c[0]) * (m.k_tp / k_bow) ** 1.5 if p.qp_cost == "power" else 1.0
        self.w = np.array([1.0, 1.0, 1.0, 1.0, w_bow])
        wm, wb = m.omega_max[0], m.omega_max[2]
        t_ahead, t_astern = m.k_tp * wm * wm, m.k_tn * wm * wm
        self.line_bounds = ((-t_astern, t_ahead), (0.0, 0.0))
        self.bow_bounds = (-m.bow_tn * wb * wb, m.bow_tp * wb * wb) if self.available[2] else (0.0, 0.0)
        beta_lim = reachable_angle(m, m.delta_max) - 1e-9
        r0x = p.r0_x
        pieces = []                                             # per unit: list of (bounds, rows)
        for k, (side, (cx, cy)) in enumerate(zip(("port", "starboard"), UNIT_COLS)):
            if not self.available[k]:                           # out of the allocation: u_k = 0
                pieces.append([("line", ((0.0, 0.0), (0.0, 0.0)), [])])
                continue
            unit = [("line", self.line_bounds, [])]
            lo, hi = sector_bounds(min(self.alpha_max, beta_lim), side, p.sector)
            if hi - lo > 1e-9 and r0x < t_ahead:
                # Edges of the translated sector (Sec. 7.3.3): a⊥ᵀ(u_k − r°) sign conditions.
                rows = [(-math.sin(hi), math.cos(hi), -math.sin(hi) * r0x),
                        (math.sin(lo), -math.cos(lo), math.sin(lo) * r0x)]
                for sgn in ((1.0,) if lo >= 0 else (-1.0,) if hi <= 0 else (1.0, -1.0)):
                    rows += boundary_chords(m, p.qp_cap_segments, sgn)
                ymax = t_ahead * math.tan(max(abs(lo), abs(hi)))
                bounds = ((r0x, t_ahead), (min(0.0, -ymax) if lo < 0 else 0.0, ymax if hi > 0 else 0.0))
                unit.append(("sector", bounds, [(cx, cy, *r, i >= 2) for i, r in enumerate(rows)]))
            pieces.append(unit)
        self.combos = [self._build(c) for c in itertools.product(*pieces)]
        self.attainable = True
        self.piece = None

    def _build(self, combo):
        """Static matrices of one combination, for the hard (s = 0) and the soft (slack) problem."""
        rows = [r for _, _, unit_rows in combo for r in unit_rows]
        lb, ub = np.empty(5), np.empty(5)
        for (cx, cy), (_, ((xl, xu), (yl, yu)), _) in zip(UNIT_COLS, combo):
            lb[cx], ub[cx], lb[cy], ub[cy] = xl, xu, yl, yu
        lb[4], ub[4] = self.bow_bounds
        g = np.zeros((len(rows), 5))
        gd = np.empty(len(rows))
        cap = np.zeros((len(rows), 5), dtype=bool)             # which rows are thrust capacity
        for i, (cx, cy, nx, ny, d, is_cap) in enumerate(rows):
            g[i, cx], g[i, cy], gd[i] = nx, ny, d
            cap[i, [cx, cy]] = is_cap
        bound_sense = np.where(lb == ub, EQ, INEQ)
        hard = dict(H=np.diag(2.0 * self.w), A=np.vstack([self.B, g]),
                    sense=np.concatenate([bound_sense, [EQ] * 3, [INEQ] * len(rows)]).astype(np.int32))
        rho = self.params.qp_slack_weight
        soft_a = np.vstack([np.hstack([self.B, np.eye(3)]), np.hstack([g, np.zeros((len(rows), 3))])])
        soft = dict(H=np.diag(np.concatenate([2.0 * self.w, [2.0 * rho] * 3])), A=soft_a,
                    sense=np.concatenate([bound_sense, [INEQ] * 3, [EQ] * 3,
                                          [INEQ] * len(rows)]).astype(np.int32))
        for prob, nv in ((hard, 5), (soft, 8)):
            prob["bu"] = np.concatenate([ub, [INF] * (nv - 5), [0.0] * 3, gd])
            prob["bl"] = np.concatenate([lb, [-INF] * (nv - 5), [0.0] * 3, [-INF] * len(rows)])
        name = tuple(n for n, _, _ in combo)
        return name, lb, ub, gd, hard, soft, (g, cap)

    def _bounds(self, lb, ub):
        """Box bounds, tightened by the optional rate limit around the last allocated u."""
        p = self.params
        if p.qp_rate_limit > 0.0 and self._u_prev is not None:
            step = p.qp_rate_limit * p.qp_dt
            lb, ub = np.maximum(lb, self._u_prev - step), np.minimum(ub, self._u_prev + step)
            if np.any(lb > ub + 1e-12):
                return None
        return lb, ub

    def _solve(self, tau, soft: bool, rate: bool):
        best = None
        tol = self.params.qp_primal_tol
        for combo in self.combos:
            name, lb0, ub0, gd, hard, sft, _ = combo
            b = self._bounds(lb0, ub0) if rate else (lb0, ub0)
            if b is None:
                continue
            lb, ub = b
            prob = sft if soft else hard
            bu, bl = prob["bu"].copy(), prob["bl"].copy()      # templates; fill in bounds and τ
            nv = len(lb) + (3 if soft else 0)
            bu[:5], bl[:5] = ub, lb
            bu[nv:nv + 3] = bl[nv:nv + 3] = tau
            x, fval, flag, _ = daqp.solve(prob["H"], np.zeros(prob["H"].shape[0]), prob["A"], bu, bl,
                                          prob["sense"], primal_tol=tol)
            if flag >= 1 and (best is None or fval < best[0]):
                best = (fval, np.array(x[:5]), combo)
        return best

    _u_prev = None
    _combo = None

    def reset(self) -> None:
        self._u_prev = None

    def allocate_forces(self, tau: np.ndarray) -> np.ndarray:
        rate = self.params.qp_rate_limit > 0.0
        best = self._solve(tau, False, rate)
        self.attainable = best is not None
        if best is None:
            best = self._solve(tau, True, rate) or self._solve(tau, True, False)
        if best is None:
            # the solver found nothing (e.g. an absurd demand): hold the last forces, never raise
            u = self._u_prev if self._u_prev is not None else np.zeros(5)
            best = (math.inf, np.array(u, float), self._combo or self.combos[0])
        _, u, combo = best
        self.piece, self._combo = combo[0], combo
        self._u_prev = u
        return u

    def at_capacity(self, u: np.ndarray) -> np.ndarray:
        """Per actuator (port, starboard, bow): is its force on a thrust bound or capacity chord?"""
        _, lb, ub, gd, _, _, (g, cap) = self._combo
        tol = 1e-7 * np.maximum(np.abs(ub - lb), 1e-12)
        hit = ((u <= lb + tol) | (u >= ub - tol)) & (lb < ub)
        if len(gd):
            on = (g @ u >= gd - 1e-7 * np.abs(gd))[:, None] & cap
            hit |= on.any(axis=0)
        return np.array([hit[0] | hit[1], hit[2] | hit[3], hit[4]])

    def allocate(self, tau):
        cmd = super().allocate(tau)
        if not self.attainable:                                 # τ error > 0: flag what limited it
            cmd.saturated = cmd.saturated | self.at_capacity(self.last_forces)
        return cmd
