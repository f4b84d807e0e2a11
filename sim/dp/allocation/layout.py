"""Thrust allocation for any thruster layout: one small QP per rudder combination on DAQP (MIT).

Extended thrust (docs/theory/allocation.md §11): each unit gives force variables in b,
- a tunnel: its thrust f along its direction (one column [c, s, x s − y c]ᵀ);
- a propeller without rudder: f along x;
- a propeller with a rudder: (F_x, F_y), on one of two convex pieces as the Cybership II QP has them
  (the x-axis, ahead or astern; or the rudder sector |F_y| ≤ tan β F_x, capped by chords of the ω_max curve);
- an azimuth: (F_x, F_y) in a cone around its present angle α, as far as it can slew in `horizon` seconds
  and never into a forbidden zone, capped by chords of the |F| = T_max circle: sequential linearisation,
  so the unit turns toward the best direction control period by control period.

    min  Σ w_i ‖f_i‖² + ρ ‖s‖²   s.t.   B f + s = τ,   f_i in its piece

The weights follow the power model: P = c |n|³ = c (T/k_T)^1.5, so w_i = c_i / k_T,i^1.5 (power per N^1.5),
normalised to the cheapest unit. Then each unit's force is inverted to (ω, δ, α) (sim.dp.allocation.inverse
for a rudder unit). Variables are scaled by the largest thrust and the moment row by the hull length.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import daqp
import numpy as np

from sim.config import Vessel
from sim.dp.allocation.base import check_tau
from sim.dp.allocation.inverse import ActuatorModel, inverse_main, main_forces
from sim.dp.allocation.params import AllocationParams, updated
from sim.dp.allocation.qp import boundary_chords, reachable_angle
from sim.interfaces import ActuatorCommand

INF = 1e30
EQ, INEQ = 5, 0
MAX_HALF_CONE = math.radians(80.0)   # an azimuth's cone stays convex and well inside a half-plane
CIRCLE_CHORDS = 4                    # chords inscribing |F| = T_max over an azimuth's cone
FREE_CHORDS = 12                     # and over the whole circle, in the relaxed problem
CONE_STEPS = 64                      # the resolution a cone's edges are found at
# When τ cannot be met, the yaw moment is kept first: a heading lost costs more than a metre (the moment row
# is in units of force × hull length; 10⁴ keeps N to about 1 % of the relative error of X and Y).
SLACK_PRIORITY = (1.0, 1.0, 1e4)


@dataclass
class Unit:
    name: str
    kind: str                    # tunnel | propeller | rudder | azimuth
    cols: tuple[int, ...]
    x: float
    y: float
    k_tp: float
    k_tn: float
    w_max: float
    weight: float
    direction: tuple[float, float] = (1.0, 0.0)
    model: ActuatorModel | None = None
    slew: float = 0.0                                 # rad/s
    zones: list[tuple[float, float]] = field(default_factory=list)   # forbidden thrust directions [rad]

    @property
    def t_ahead(self) -> float:
        return self.k_tp * self.w_max ** 2

    @property
    def t_astern(self) -> float:
        return self.k_tn * self.w_max ** 2


def _in_zone(a: float, zones) -> bool:
    """Direction a inside one of the sectors [lo, hi] (counted from lo the positive way round)."""
    two_pi = 2.0 * math.pi
    return any((a - lo) % two_pi <= hi - lo for lo, hi in zones)


def _first_in_zone(angles: np.ndarray, zones) -> int:
    """Index of the first of `angles` inside a zone (len(angles) if none): _in_zone on all of them at once."""
    inside = np.zeros(angles.shape, dtype=bool)
    for lo, hi in zones:
        inside |= np.remainder(angles - lo, 2.0 * math.pi) <= hi - lo
    hit = np.flatnonzero(inside)
    return int(hit[0]) if hit.size else angles.size


def allowed_cone(alpha: float, reach: float, zones) -> tuple[float, float] | None:
    """The directions [lo, hi] (lo ≤ alpha ≤ hi, unwrapped) an azimuth at alpha can point its thrust at within
    `reach` rad without entering a forbidden zone, in 64 steps each way; None when alpha itself is in one."""
    if _in_zone(alpha, zones):
        return None
    reach = min(reach, MAX_HALF_CONE)
    steps = np.arange(1, CONE_STEPS + 1)
    up, down = alpha + reach * steps / CONE_STEPS, alpha - reach * steps / CONE_STEPS
    i, j = _first_in_zone(up, zones), _first_in_zone(down, zones)
    return (float(down[j - 1]) if j else alpha), (float(up[i - 1]) if i else alpha)


def waypoint(alpha: float, goal: float, zones) -> float:
    """The angle to command an azimuth at alpha that should point at goal: goal, or the nearer edge of the
    forbidden zone it lies in; if the shorter way round crosses a zone, a point 90° along the other way
    (the drive always turns the shorter way)."""
    two_pi = 2.0 * math.pi
    for lo, hi in zones:
        if (goal - lo) % two_pi <= hi - lo:
            into, past = (goal - lo) % two_pi, hi - lo - (goal - lo) % two_pi
            goal = lo - 1e-6 if into <= past else hi + 1e-6
    turn = (goal - alpha + math.pi) % two_pi - math.pi
    path = [alpha + turn * k / 32 for k in range(1, 33)]
    if any(_in_zone(a, zones) for a in path):
        other = turn - math.copysign(two_pi, turn)
        return (alpha + math.copysign(min(abs(other), math.pi / 2), other) + math.pi) % two_pi - math.pi
    return (goal + math.pi) % two_pi - math.pi


def units_of(vessel: Vessel) -> list[Unit]:
    units, col = [], 0
    for t in vessel.thrusters:
        c = 2.0 * math.pi * vessel.rho * t.k_q * t.diameter ** 5
        weight = c / t.k_tp ** 1.5 if c > 0.0 else 1.0 / t.k_tp ** 1.5
        common = dict(name=t.name, x=t.position[0], y=t.position[1], k_tp=t.k_tp, k_tn=t.k_tn,
                      w_max=t.omega_max, weight=weight)
        if t.type == "tunnel":
            a = math.radians(t.direction_deg)
            units.append(Unit(kind="tunnel", cols=(col,), direction=(math.cos(a), math.sin(a)), **common))
            col += 1
        elif t.type == "propeller" and t.rudder is None:
            units.append(Unit(kind="propeller", cols=(col,), **common))
            col += 1
        elif t.type == "propeller":
            r = t.rudder
            model = ActuatorModel(t.k_tp, t.k_tn, r.k_lw, r.k_ld1, r.k_ld2, r.k_dw, r.k_dd1, r.k_dd2, 0.0, 0.0,
                                  (t.omega_max, t.omega_max, 0.0), math.radians(r.delta_max_deg), ())
            units.append(Unit(kind="rudder", cols=(col, col + 1), model=model, **common))
            col += 2
        else:
            zones = [(math.radians(lo), math.radians(hi)) for lo, hi in t.forbidden_zones_deg]
            units.append(Unit(kind="azimuth", cols=(col, col + 1), slew=math.radians(t.slew_rate_deg),
                              zones=zones, **common))
            col += 2
    low = min(u.weight for u in units)
    for u in units:
        u.weight /= low
    return units


class LayoutAllocator:
    """`allocate(tau) -> ActuatorCommand` (ω per unit, δ per rudder, α per azimuth) for any layout."""

    def __init__(self, vessel: Vessel, params: AllocationParams, horizon: float = 1.0, method: str = "qp"):
        self.vessel = vessel
        self.method = method              # "pinv": rudders held at zero; "qp", "rudder": used
        self.params = params
        self.horizon = horizon
        self.units = units_of(vessel)
        self.n = sum(len(u.cols) for u in self.units)
        self.rudders = [i for i, u in enumerate(self.units) if u.kind == "rudder"]
        self.azimuths = [i for i, u in enumerate(self.units) if u.kind == "azimuth"]
        self.available = (True,) * len(self.units)
        self.alpha = np.zeros(len(self.azimuths))        # the azimuths' angles the cones are built around
        self._target = np.zeros(len(self.azimuths))      # and the angles they are turning to
        self.t_scale = max(max(u.t_ahead, u.t_astern) for u in self.units)
        self.l_scale = vessel.hull.length
        B = np.zeros((3, self.n))
        for u in self.units:
            if len(u.cols) == 1:
                c, s = u.direction
                B[:, u.cols[0]] = (c, s, u.x * s - u.y * c)
            else:
                B[:, u.cols[0]] = (1.0, 0.0, -u.y)
                B[:, u.cols[1]] = (0.0, 1.0, u.x)
        self.B = B
        self.w = np.array([u.weight for u in self.units for _ in u.cols])
        self.last_forces = np.zeros(self.n)
        self.attainable = True
        self._started = False
        self._rebuild()

    # -- parameters and availability
    @property
    def alpha_max(self) -> float:
        return math.radians(self.params.alpha_max_deg)

    def configure(self, **changes) -> dict:
        self.params = updated(self.params, changes)
        self._rebuild()
        return self.params.model_dump()

    def set_available(self, available) -> None:
        available = tuple(bool(a) for a in available)
        if len(available) != len(self.units):
            raise ValueError(f"available: one flag per thruster ({', '.join(u.name for u in self.units)})")
        self.available = available
        self._rebuild()

    def set_feedback(self, alpha) -> None:
        """The azimuths' present angles [rad] (the drives' feedback): the next cones are built around them."""
        self.alpha = np.asarray(alpha, dtype=float).reshape(len(self.azimuths))
        if not self._started:
            self._target, self._started = self.alpha.copy(), True

    def reset(self) -> None:
        """No state is carried between calls but the azimuth angles (set_feedback)."""

    def _rebuild(self) -> None:
        """The rudder units' pieces: (bounds, rows) per piece, in scaled variables; the azimuths' rows when free
        to point anywhere; the QP's fixed parts."""
        ts = self.t_scale
        self._free_rows = {}
        for k in self.azimuths:
            u, t = self.units[k], self.units[k].t_ahead / ts
            self._free_rows[k] = [(*u.cols, math.cos(a0), math.sin(a0), t * math.cos(math.pi / FREE_CHORDS))
                                  for a0 in np.linspace(0.0, 2.0 * math.pi, FREE_CHORDS, endpoint=False)]
        self._az_rows = [None] * len(self.azimuths)
        self._Bs = self.B.copy()
        self._Bs[2] /= self.l_scale
        self._H = {}
        self.pieces = []
        for i in self.rudders:
            u = self.units[i]
            line = ((-u.t_astern / ts, u.t_ahead / ts), (0.0, 0.0), [])
            beta = min(self.alpha_max, reachable_angle(u.model, u.model.delta_max) - 1e-9)
            if not self.available[i] or beta <= 1e-9 or self.method == "pinv":
                self.pieces.append([line])
                continue
            rows = [(-math.sin(beta), math.cos(beta), 0.0), (-math.sin(beta), -math.cos(beta), 0.0)]
            for sgn in (1.0, -1.0):
                rows += [(nx, ny, d / ts) for nx, ny, d in boundary_chords(u.model, self.params.qp_cap_segments, sgn)]
            ymax = u.t_ahead * math.tan(beta) / ts
            self.pieces.append([line, ((0.0, u.t_ahead / ts), (-ymax, ymax), rows)])

    # -- allocation
    def _bounds_and_rows(self, combo, free: bool = False):
        """Bounds and rows of one combination; `free`: every azimuth may point anywhere (the relaxed problem
        that says where it should turn to). The azimuths' rows are built once per allocation (_azimuth_rows)."""
        ts = self.t_scale
        lb, ub = np.zeros(self.n), np.zeros(self.n)
        rows = []
        for k, u in enumerate(self.units):
            on = self.available[k]
            if u.kind in ("tunnel", "propeller"):
                c = u.cols[0]
                lb[c], ub[c] = (-u.t_astern / ts, u.t_ahead / ts) if on else (0.0, 0.0)
            elif u.kind == "rudder":
                (xl, xu), (yl, yu), unit_rows = combo[self.rudders.index(k)]
                cx, cy = u.cols
                lb[cx], ub[cx], lb[cy], ub[cy] = xl, xu, yl, yu
                rows += [(cx, cy, nx, ny, d) for nx, ny, d in unit_rows]
            elif on:                               # an azimuth (off: bounds stay zero, no force)
                cx, cy = u.cols
                t = u.t_ahead / ts
                az_rows = self._free_rows[k] if free else self._az_rows[self.azimuths.index(k)]
                if az_rows is None:                # inside a forbidden zone: no force until it is out
                    continue
                lb[cx], ub[cx], lb[cy], ub[cy] = -t, t, -t, t
                rows += az_rows
        return lb, ub, rows

    def _azimuth_rows(self) -> None:
        """Each azimuth's rows for this allocation: its cone's two edges and chords of the circle over it."""
        self._az_rows = []
        for j, k in enumerate(self.azimuths):
            u = self.units[k]
            cone = self._cone(u, float(self.alpha[j]), float(self._target[j]))
            if cone is None:
                self._az_rows.append(None)
                continue
            cx, cy = u.cols
            t = u.t_ahead / self.t_scale
            lo, hi = cone
            rows = [(cx, cy, math.sin(lo), -math.cos(lo), 0.0),      # left of the lo edge
                    (cx, cy, -math.sin(hi), math.cos(hi), 0.0)]      # right of the hi edge
            edges = np.linspace(lo, hi, CIRCLE_CHORDS + 1)
            for a0, a1 in zip(edges[:-1], edges[1:]):
                mid, half = 0.5 * (a0 + a1), 0.5 * (a1 - a0)
                rows.append((cx, cy, math.cos(mid), math.sin(mid), t * math.cos(half)))
            self._az_rows.append(rows)

    def _cone(self, u: Unit, alpha: float, target: float) -> tuple[float, float] | None:
        """Where the unit's thrust may point over the next `horizon` s: from its angle toward its target, as far as
        it slews, a little the other way (it may overshoot by a step), never into a forbidden zone."""
        cone = allowed_cone(alpha, u.slew * self.horizon, u.zones)
        if cone is None:
            return None
        lo, hi = cone
        back = min(u.slew * self.horizon, math.radians(2.0))
        turn = (target - alpha + math.pi) % (2.0 * math.pi) - math.pi
        return (max(lo, alpha - back), hi) if turn >= 0.0 else (lo, min(hi, alpha + back))

    def _solve(self, tau_s: np.ndarray, combo, free: bool = False, slack=SLACK_PRIORITY):
        lb, ub, rows = self._bounds_and_rows(combo, free)
        n, m = self.n, len(rows)
        G = np.zeros((m, n))
        if m:
            r = np.array(rows)
            at = np.arange(m)
            G[at, r[:, 0].astype(int)], G[at, r[:, 1].astype(int)] = r[:, 2], r[:, 3]
            gd = r[:, 4]
        else:
            gd = np.empty(0)
        H = self._H.get(slack)
        if H is None:
            rho = self.params.qp_slack_weight
            H = self._H[slack] = np.diag(np.concatenate([2.0 * self.w, 2.0 * rho * np.array(slack)]))
        A = np.vstack([np.hstack([self._Bs, np.eye(3)]), np.hstack([G, np.zeros((m, 3))])])
        bu = np.concatenate([ub, [INF] * 3, tau_s, gd])
        bl = np.concatenate([lb, [-INF] * 3, tau_s, [-INF] * m])
        sense = np.concatenate([np.where(lb == ub, EQ, INEQ), [INEQ] * 3, [EQ] * 3, [INEQ] * m]).astype(np.int32)
        x, fval, flag, _ = daqp.solve(H, np.zeros(n + 3), A, bu, bl, sense)
        return (fval, np.array(x)) if flag >= 1 else None

    def _best(self, tau_s: np.ndarray, free: bool, slack=SLACK_PRIORITY):
        best = None
        for combo in itertools.product(*self.pieces):
            sol = self._solve(tau_s, combo, free, slack)
            if sol is not None and (best is None or sol[0] < best[0]):
                best = sol
        return best

    def _targets(self, tau_s: np.ndarray) -> None:
        """Where each azimuth should point: its force's direction in the relaxed problem (free azimuths), moved
        out of a forbidden zone to its nearer edge, and reached without crossing one."""
        free = self._best(tau_s, True) if self.azimuths else None
        for j, k in enumerate(self.azimuths):
            u = self.units[k]
            if free is None:
                continue
            fx, fy = free[1][u.cols[0]], free[1][u.cols[1]]
            if math.hypot(fx, fy) * self.t_scale < 0.01 * u.t_ahead:
                continue                                   # not needed: it stays where it is
            self._target[j] = waypoint(float(self.alpha[j]), math.atan2(fy, fx), u.zones)

    def _scaled(self, tau) -> np.ndarray:
        """τ in the QP's variables: forces over the largest thrust, the moment over it times the hull length."""
        return np.array([tau[0], tau[1], tau[2] / self.l_scale]) / self.t_scale

    def allocate_forces(self, tau: np.ndarray) -> np.ndarray:
        tau_s = self._scaled(tau)
        self._targets(tau_s)
        self._azimuth_rows()
        best = self._best(tau_s, False)
        if best is None:                          # the solver found nothing: hold the last forces, never raise
            return self.last_forces.copy()
        x = best[1]
        self.attainable = bool(np.max(np.abs(x[self.n:])) < 1e-6)
        f = x[:self.n] * self.t_scale
        for k, u in enumerate(self.units):
            if not self.available[k]:
                f[list(u.cols)] = 0.0        # exactly: the solver leaves ~1e-16 on a variable bounded at zero
        return f

    def capacity(self) -> np.ndarray:
        """Force each axis can get on its own [N, N, N m] with the other two at zero, the azimuths free to turn
        (the relaxed problem)."""
        big = 10.0 * sum(max(u.t_ahead, u.t_astern) for u in self.units)
        cap = np.zeros(3)
        for j in range(3):
            vals = []
            for sgn in (1.0, -1.0):
                tau = np.zeros(3)
                tau[j] = sgn * big * (self.l_scale if j == 2 else 1.0)
                sol = self._best(self._scaled(tau), True, tuple(1.0 if i == j else 1e6 for i in range(3)))
                f = sol[1][:self.n] * self.t_scale if sol is not None else np.zeros(self.n)
                vals.append(abs(float((self.B @ f)[j])))
            cap[j] = max(min(vals), 1e-6)
        return cap

    def allocate(self, tau) -> ActuatorCommand:
        f = self.allocate_forces(check_tau(tau))
        self.last_forces = f
        return self.command(f)

    def command(self, f) -> ActuatorCommand:
        """Each unit's force -> (ω, δ, α) within its limits; τ is what that command produces."""
        p = self.params
        omega, delta, alpha, sat = [], [], [], []
        for k, u in enumerate(self.units):
            if u.kind in ("tunnel", "propeller"):
                t = float(f[u.cols[0]])
                w = math.sqrt(t / u.k_tp) if t >= 0.0 else -math.sqrt(-t / u.k_tn)
            elif u.kind == "rudder":
                w, d, s = inverse_main(u.model, float(f[u.cols[0]]), float(f[u.cols[1]]), p.inverse, p.newton_tol,
                                       p.newton_max_iter)
                delta.append(d)
                sat.append(s)
                omega.append(w)
                continue
            else:
                fx, fy = float(f[u.cols[0]]), float(f[u.cols[1]])
                t = math.hypot(fx, fy)
                j = self.azimuths.index(k)
                alpha.append(float(self._target[j]))       # it turns toward the target; f lies on its way
                w = math.sqrt(t / u.k_tp)
            s = abs(w) > u.w_max * (1.0 + 1e-9)
            omega.append(math.copysign(min(abs(w), u.w_max), w))
            sat.append(s)
        # τ as the units push now: an azimuth along its force (it is on its way to the target)
        now = [math.atan2(f[self.units[k].cols[1]], f[self.units[k].cols[0]]) if abs(omega[k]) > 0.0 else alpha[j]
               for j, k in enumerate(self.azimuths)]
        tau = self.forward(omega, delta, now)
        return ActuatorCommand(omega=np.array(omega), delta=np.array(delta), saturated=np.array(sat),
                               tau=np.array(tau), alpha=np.array(alpha))

    def forward(self, omega, delta, alpha) -> tuple[float, float, float]:
        """τ (7.5) of a command at steady state (no lags)."""
        X = Y = N = 0.0
        for k, u in enumerate(self.units):
            w = omega[k]
            if u.kind == "rudder":
                fx, fy = main_forces(u.model, w, delta[self.rudders.index(k)])
            else:
                t = (u.k_tp if w >= 0.0 else u.k_tn) * abs(w) * w
                if u.kind == "azimuth":
                    a = alpha[self.azimuths.index(k)]
                    fx, fy = t * math.cos(a), t * math.sin(a)
                else:
                    fx, fy = t * u.direction[0], t * u.direction[1]
            X, Y, N = X + fx, Y + fy, N + u.x * fy - u.y * fx
        return X, Y, N
