"""Inverse actuator map: desired unit force -> (shaft speed ω [rev/s], rudder angle δ [rad]).

Lindegaard (2003) App. D.4; docs/theory/allocation.md §4. The exact inverse runs Newton on the forward
model (E.5)-(E.7), seeded by the closed form with the thesis' best velocity correction, variant c
(Table D.4/D.5).
The closed forms a, b, c themselves (≤ 2 % force error) are available as options.

Scalar, plain-float code on purpose: the allocator calls this for two or three actuators per
control step, where numpy's per-call overhead would dominate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from sim.config import Vessel
from sim.plant.actuators import Geometry, delta_limit, omega_limits

# Lateral forces at or below this are treated as exactly zero (δ = 0). It only absorbs the
# rounding left on a unit that the allocator put on the x-axis (~1e-17 N).
LATERAL_EPS = 1e-12

# Shaft speeds within this relative margin of ω_max are clipped without raising the flag: a QP
# solution on a thrust bound can sit a solver tolerance beyond it.
OMEGA_SLACK = 1e-9

# Velocity corrections re-expressed in the desired forces (D.71)-(D.75), Tables D.4/D.5:
# ΔL̂ = 1 + cL1 √Fx + cL2 g(|Fy|),  ΔD̂ = 1 + cD1 √Fx + cD2 g(|Fy|), with g per variant.
_VARIANTS = {
    "a": (0.3396, 0.0883, 0.1559, 0.0405),
    "b": (0.3189, 0.0871, 0.1464, 0.0400),
    "c": (0.3341, 0.4168, 0.1529, 0.1923),
}
_C_DEN = (3.512, 3.366)   # variant c: |Fy| / (1 + k Fx), lift and drag


@dataclass(frozen=True)
class ActuatorModel:
    """Plain-float copy of the vessel's actuator constants (sim.config.Actuators)."""
    k_tp: float
    k_tn: float
    k_lw: float
    l1: float
    l2: float
    k_dw: float
    d1: float
    d2: float
    bow_tp: float
    bow_tn: float
    omega_max: tuple[float, float, float]
    delta_max: float
    xy: tuple[tuple[float, float], ...]   # (l_x, l_y) of port, starboard, bow

    @classmethod
    def of(cls, vessel: Vessel) -> ActuatorModel:
        a = vessel.actuators
        r = a.rudder
        xy = Geometry.of(vessel).xy
        return cls(a.main.k_tp, a.main.k_tn, r.k_lw, r.k_ld1, r.k_ld2, r.k_dw, r.k_dd1, r.k_dd2,
                   a.bow.k_tp, a.bow.k_tn, tuple(float(w) for w in omega_limits(vessel)),
                   delta_limit(vessel), tuple((float(x), float(y)) for x, y in xy))


# --------------------------------------------------------------------------- forward (scalar)

def main_forces(m: ActuatorModel, w: float, d: float) -> tuple[float, float]:
    """(F_x, F_y) of one propeller-rudder unit, (E.5)-(E.8); no rudder force astern."""
    if w < 0.0:
        return -m.k_tn * w * w, 0.0
    t = m.k_tp * w * w
    ad = abs(d)
    drag = t * (1.0 + m.k_dw * w) * (m.d1 * ad + m.d2 * d * d)
    lift = t * (1.0 + m.k_lw * w) * (m.l1 + m.l2 * ad) * d
    return t - drag, lift


def bow_force(m: ActuatorModel, w: float) -> float:
    """Sway force of the bow tunnel thruster (E.5), (D.52)."""
    return (m.bow_tp if w >= 0.0 else m.bow_tn) * abs(w) * w


def tau_of(m: ActuatorModel, omega, delta) -> tuple[float, float, float]:
    """τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5); equals sim.actuators.actuator_forces."""
    f1 = main_forces(m, omega[0], delta[0])
    f2 = main_forces(m, omega[1], delta[1])
    f3 = bow_force(m, omega[2])
    (x1, y1), (x2, y2), (x3, _) = m.xy
    return (f1[0] + f2[0], f1[1] + f2[1] + f3,
            x1 * f1[1] - y1 * f1[0] + x2 * f2[1] - y2 * f2[0] + x3 * f3)


# --------------------------------------------------------------------------- inverse

def _astern_or_plain(k_tp: float, k_tn: float, f: float) -> float:
    """Shaft speed for a pure thrust f (δ = 0), inverting (E.5)."""
    return math.sqrt(f / k_tp) if f >= 0.0 else -math.sqrt(-f / k_tn)


def closed_form(m: ActuatorModel, fx: float, fy_abs: float, variant: str = "c"):
    """Steps 2-3 of docs/theory/allocation.md §4: rudder angle x = |δ| from the quadratic, then T and ω.

    Returns (ω, x) or None when the direction is not attainable (no positive root, 1 − C_D ΔD̂ ≤ 0).
    """
    cl1, cl2, cd1, cd2 = _VARIANTS[variant]
    sx = math.sqrt(fx)
    if variant == "a":
        dl, dd = 1.0 + cl1 * sx + cl2 * fy_abs, 1.0 + cd1 * sx + cd2 * fy_abs
    elif variant == "b":
        sy = math.sqrt(fy_abs)
        dl, dd = 1.0 + cl1 * sx + cl2 * sy, 1.0 + cd1 * sx + cd2 * sy
    else:
        dl = 1.0 + cl1 * sx + cl2 * fy_abs / (1.0 + _C_DEN[0] * fx)
        dd = 1.0 + cd1 * sx + cd2 * fy_abs / (1.0 + _C_DEN[1] * fx)
    t = fy_abs / fx                                              # tan β (D.48)
    a = dl * m.l2 + t * dd * m.d2
    b = dl * m.l1 + t * dd * m.d1
    disc = b * b + 4.0 * a * t
    if disc < 0.0 or b + math.sqrt(disc) <= 0.0:
        return None
    x = 2.0 * t / (b + math.sqrt(disc))     # smallest positive root of a x² + b x − t = 0, stable form
    return _thrust_at(m, fx, x, dd), x


def _thrust_at(m: ActuatorModel, fx: float, x: float, dd: float) -> float | None:
    """ω from T = F_x / (1 − C_D(x) ΔD̂) (D.49)."""
    den = 1.0 - (m.d1 * x + m.d2 * x * x) * dd
    if den <= 0.0:
        return None
    return math.sqrt(fx / den / m.k_tp)


def _newton(m: ActuatorModel, fx: float, fy: float, w: float, x: float, tol: float, iters: int):
    """Solve (E.6)-(E.8) for (ω, x = |δ|) given F_x > 0 and F_y = fy > 0. Returns (ω, x, ok)."""
    k, kdw, klw, d1, d2, l1, l2 = m.k_tp, m.k_dw, m.k_lw, m.d1, m.d2, m.l1, m.l2
    eps = tol * math.hypot(fx, fy)
    for _ in range(iters + 1):
        t = k * w * w
        cd = d1 * x + d2 * x * x
        cl = l1 * x + l2 * x * x
        gd = 1.0 + kdw * w
        gl = 1.0 + klw * w
        r1 = t * (1.0 - gd * cd) - fx
        r2 = t * gl * cl - fy
        if abs(r1) <= eps and abs(r2) <= eps:
            return w, x, True
        j11 = k * (2.0 * w * (1.0 - gd * cd) - w * w * kdw * cd)
        j12 = -t * gd * (d1 + 2.0 * d2 * x)
        j21 = k * (2.0 * w * gl + w * w * klw) * cl
        j22 = t * gl * (l1 + 2.0 * l2 * x)
        det = j11 * j22 - j12 * j21
        if det == 0.0 or not math.isfinite(det):
            break
        w -= (r1 * j22 - r2 * j12) / det
        x -= (j11 * r2 - j21 * r1) / det
        if not (w > 0.0 and math.isfinite(x)):
            break
    return w, x, False


def _surge_at_max_rudder(m: ActuatorModel, fx: float, x: float, tol: float, iters: int) -> float:
    """Step 4 of docs/theory/allocation.md §4 with the exact model: keep F_x at |δ| = x, solve
    k ω²(1 − (1 + k_Dω ω) C_D) = F_x."""
    cd = m.d1 * x + m.d2 * x * x
    w = math.sqrt(fx / (m.k_tp * max(1.0 - cd, 1e-6)))
    for _ in range(iters + 2):
        g = 1.0 - (1.0 + m.k_dw * w) * cd
        r = m.k_tp * w * w * g - fx
        if abs(r) <= tol * fx:
            break
        dr = m.k_tp * (2.0 * w * g - w * w * m.k_dw * cd)
        if dr <= 0.0:
            break
        w -= r / dr
    return w


def inverse_main(m: ActuatorModel, fx: float, fy: float, method: str = "exact",
                 tol: float = 1e-12, iters: int = 8) -> tuple[float, float, bool]:
    """(F_x, F_y) of a propeller-rudder unit -> (ω, δ, saturated), (D.48)-(D.49) and
    the steps 1-4 of docs/theory/allocation.md §4.

    δ has the sign of F_y (App. D.4.3). `saturated` means the force could not be met: lateral force
    asked with F_x ≤ 0, a direction beyond δ_max (surge kept, sway lost), or |ω| > ω_max.
    """
    w_max = m.omega_max[0]
    fy_abs = abs(fy)
    sat = False
    if fy_abs <= LATERAL_EPS or fx <= 0.0:                     # step 1: δ = 0
        sat = fy_abs > LATERAL_EPS
        w, d = _astern_or_plain(m.k_tp, m.k_tn, fx), 0.0
    else:
        seed = closed_form(m, fx, fy_abs, "c" if method == "exact" else method)
        x = None
        if method == "exact":
            w0, x0 = seed if (seed is not None and seed[0] is not None) else (math.sqrt(fx / m.k_tp), m.delta_max)
            w, x, ok = _newton(m, fx, fy_abs, w0, x0, tol, iters)
            if not ok:
                x = None
        elif seed is not None and seed[0] is not None:
            w, x = seed
        if x is None or x > m.delta_max:                       # step 4: clamp the rudder
            sat = True
            x = m.delta_max
            if method == "exact":
                w = _surge_at_max_rudder(m, fx, x, tol, iters)
            else:
                _, cl2, cd1, cd2 = _VARIANTS[method]
                w = _thrust_at(m, fx, x, 1.0 + cd1 * math.sqrt(fx))   # ΔD̂ at the surge force
                w = w if w is not None else w_max
        d = math.copysign(x, fy)
    if abs(w) > w_max:
        sat = sat or abs(w) > w_max * (1.0 + OMEGA_SLACK)
        w = math.copysign(w_max, w)
    return w, d, sat


def inverse_bow(m: ActuatorModel, f: float) -> tuple[float, bool]:
    """Bow sway force -> (ω₃, saturated); ω₃ > 0 pushes to starboard (docs/theory/allocation.md §4)."""
    w = _astern_or_plain(m.bow_tp, m.bow_tn, f)
    w_max = m.omega_max[2]
    if abs(w) > w_max:
        return math.copysign(w_max, w), abs(w) > w_max * (1.0 + OMEGA_SLACK)
    return w, False
