"""What every allocation method shares: parameters, the force vector u, and u -> ActuatorCommand.

Force allocation produces the extended thrust in newtons (F_u = I, docs/theory/allocation.md §1)
    u = [u1x, u1y, u2x, u2y, u3]  (port unit, starboard unit, bow sway force),
and the inverse actuator map (inverse.py) turns it into shaft speeds and rudder angles.
"""
from __future__ import annotations

import math

import numpy as np

from sim.config import Vessel
from sim.dp.allocation.inverse import ActuatorModel, inverse_bow, inverse_main, tau_of
from sim.dp.allocation.params import AllocationParams, updated
from sim.interfaces import ActuatorCommand

UNIT_COLUMNS = ((0, 1), (2, 3), (4,))   # the columns of u each thruster gives: port, starboard, bow


def configuration_matrix(vessel: Vessel) -> np.ndarray:
    """B of (7.10)-(7.12) for u = [u1x, u1y, u2x, u2y, u3]; bow fixed at α₃ = 90°."""
    a = vessel.actuators
    (x1, y1), (x2, y2), x3 = a.port_xy, a.starboard_xy, a.bow_x
    return np.array([[1.0, 0.0, 1.0, 0.0, 0.0],
                     [0.0, 1.0, 0.0, 1.0, 1.0],
                     [-y1, x1, -y2, x2, x3]])


def check_tau(tau) -> np.ndarray:
    t = np.asarray(tau, dtype=float)
    if t.shape != (3,):
        raise ValueError(f"tau: expected shape (3,) [N, N, N·m], got {t.shape}")
    if not all(map(math.isfinite, t.tolist())):      # on floats: runs every control period
        raise ValueError("tau: every component must be a finite number")
    return t


class Allocator:
    """Base class: `allocate(tau) -> ActuatorCommand`, `configure(**changes)` live."""
    method = ""

    def __init__(self, vessel: Vessel, params: AllocationParams):
        self.vessel = vessel
        self.model = ActuatorModel.of(vessel)
        self.B = configuration_matrix(vessel)
        self.params = params
        self.last_forces = np.zeros(5)
        self.available = (True, True, True)     # port, starboard, bow in the allocation (sim/dp/thrusters.py)
        self._rebuild()

    # -- parameters
    def _rebuild(self) -> None:
        """Recompute the constant matrices after a parameter change (Sec. 7.3.2)."""

    def configure(self, **changes) -> dict:
        """Validate and apply parameter changes atomically; returns the applied parameter set.

        Raises ValueError (sim.config.ConfigError) naming the field and its allowed range.
        """
        self.params = updated(self.params, changes)
        self._rebuild()
        return self.params.model_dump()

    def set_available(self, available) -> None:
        """Take thrusters out of the allocation (tripped, or disabled by the operator) or put them back: the
        methods allocate to the ones left (docs/theory/allocation.md §9)."""
        available = tuple(bool(a) for a in available)
        if len(available) != 3:
            raise ValueError("available: one flag per thruster (port, starboard, bow)")
        if available != self.available:
            self.available = available
            self._rebuild()
            self.reset()

    def reset(self) -> None:
        """Forget any state carried between calls (the QP's rate-limit memory)."""

    @property
    def alpha_max(self) -> float:
        return math.radians(self.params.alpha_max_deg)

    @staticmethod
    def schema() -> dict:
        return AllocationParams.model_json_schema()

    # -- allocation
    def allocate_forces(self, tau: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def allocate(self, tau) -> ActuatorCommand:
        u = self.allocate_forces(check_tau(tau))
        if not all(self.available):            # never a force on a thruster out of the allocation
            u = np.array(u, dtype=float)
            u[[c for i, cols in enumerate(UNIT_COLUMNS) if not self.available[i] for c in cols]] = 0.0
        self.last_forces = u
        return self.command(u)

    def command(self, u) -> ActuatorCommand:
        """Inverse-map u to (ω, δ) within limits; τ is what that command really produces."""
        m, p = self.model, self.params
        u = u.tolist() if isinstance(u, np.ndarray) else [float(v) for v in u]   # floats once, not per element
        inv, tol, iters = p.inverse, p.newton_tol, p.newton_max_iter
        w1, d1, s1 = inverse_main(m, u[0], u[1], inv, tol, iters)
        w2, d2, s2 = inverse_main(m, u[2], u[3], inv, tol, iters)
        w3, s3 = inverse_bow(m, u[4])
        omega, delta = (w1, w2, w3), (d1, d2)
        return ActuatorCommand(omega=np.array(omega), delta=np.array(delta),
                               saturated=np.array((s1, s2, s3)), tau=np.array(tau_of(m, omega, delta)))
