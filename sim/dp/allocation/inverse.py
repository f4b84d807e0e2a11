"""Inverse actuator map: desired unit force -> (shaft speed ω [rev/s], rudder angle δ [rad]).

Lindegaard (2003) App. D.4; docs/theory/allocation.md §4. The exact inverse runs Newton on the forward
model (E.5)-(E.7), seeded by the closed form with the thesis' best velocity correction, variant c
(Table D.4/D.5).
The closed forms a, b, c themselves (≤ 2 % force error) are available as options.

The arithmetic is the compiled kernels of sim/kernels/allocation.py; these are their named entry points.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim.config import Vessel
from sim.kernels import allocation as ka
from sim.plant.actuators import Geometry, delta_limit, omega_limits

# Lateral forces at or below LATERAL_EPS are treated as exactly zero (δ = 0): it only absorbs the
# rounding left on a unit that the allocator put on the x-axis (~1e-17 N). Shaft speeds within
# OMEGA_SLACK (relative) of ω_max are clipped without raising the flag: a QP solution on a thrust
# bound can sit a solver tolerance beyond it. Velocity corrections (D.71)-(D.75), Tables D.4/D.5:
# ΔL̂ = 1 + cL1 √Fx + cL2 g(|Fy|), ΔD̂ = 1 + cD1 √Fx + cD2 g(|Fy|), with g per variant (VARIANTS).
LATERAL_EPS, OMEGA_SLACK = ka.LATERAL_EPS, ka.OMEGA_SLACK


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


    @cached_property
    def params(self) -> np.ndarray:
        """The constants as the kernels' `mp` array (sim/kernels/allocation.py)."""
        return np.array([self.k_tp, self.k_tn, self.k_lw, self.l1, self.l2, self.k_dw, self.d1, self.d2,
                         self.bow_tp, self.bow_tn, self.omega_max[0], self.omega_max[2], self.delta_max])

    @cached_property
    def xy_array(self) -> np.ndarray:
        return np.array(self.xy, dtype=float)


METHODS = {"exact": 0, "a": 1, "b": 2, "c": 3}   # inverse-map codes of sim/kernels/allocation.py


# --------------------------------------------------------------------------- forward

def main_forces(m: ActuatorModel, w: float, d: float) -> tuple[float, float]:
    """(F_x, F_y) of one propeller-rudder unit, (E.5)-(E.8); no rudder force astern."""
    return ka.main_forces(m.params, float(w), float(d))


def bow_force(m: ActuatorModel, w: float) -> float:
    """Sway force of the bow tunnel thruster (E.5), (D.52)."""
    return ka.bow_force(m.params, float(w))


def tau_of(m: ActuatorModel, omega, delta) -> np.ndarray:
    """τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5); equals sim.actuators.actuator_forces."""
    return ka.tau_of(m.params, m.xy_array, np.asarray(omega, dtype=float), np.asarray(delta, dtype=float))


# --------------------------------------------------------------------------- inverse

def closed_form(m: ActuatorModel, fx: float, fy_abs: float, variant: str = "c"):
    """Steps 2-3 of docs/theory/allocation.md §4: rudder angle x = |δ| from the quadratic, then T and ω.

    Returns (ω, x) or None when the direction is not attainable (no positive root); ω is None when
    1 − C_D ΔD̂ ≤ 0.
    """
    ok, w, x = ka.closed_form(m.params, float(fx), float(fy_abs), METHODS[variant])
    if not ok:
        return None
    return (None if math.isnan(w) else w), x


def inverse_main(m: ActuatorModel, fx: float, fy: float, method: str = "exact",
                 tol: float = 1e-12, iters: int = 8) -> tuple[float, float, bool]:
    """(F_x, F_y) of a propeller-rudder unit -> (ω, δ, saturated), (D.48)-(D.49) and
    the steps 1-4 of docs/theory/allocation.md §4.

    δ has the sign of F_y (App. D.4.3). `saturated` means the force could not be met: lateral force
    asked with F_x ≤ 0, a direction beyond δ_max (surge kept, sway lost), or |ω| > ω_max.
    """
    return ka.inverse_main(m.params, float(fx), float(fy), METHODS[method], float(tol), int(iters))


def inverse_bow(m: ActuatorModel, f: float) -> tuple[float, bool]:
    """Bow sway force -> (ω₃, saturated); ω₃ > 0 pushes to starboard (docs/theory/allocation.md §4)."""
    return ka.inverse_bow(m.params, float(f))


def command(m: ActuatorModel, u: np.ndarray, method: str, tol: float, iters: int):
    """u = [u1x, u1y, u2x, u2y, u3] -> (ω, δ, saturated, τ of the command): both mains and the bow at once."""
    return ka.command(np.asarray(u, dtype=float), m.params, m.xy_array, METHODS[method], float(tol), int(iters))
