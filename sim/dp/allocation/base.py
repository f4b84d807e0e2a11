"""What every allocation method shares: parameters, the force vector u, and u -> ActuatorCommand.

Force allocation produces the extended thrust in newtons (F_u = I, docs/theory/allocation.md §1)
    u = [u1x, u1y, u2x, u2y, u3]  (port unit, starboard unit, bow sway force),
and the inverse actuator map (inverse.py) turns it into shaft speeds and rudder angles.
"""
from __future__ import annotations

import math

import numpy as np

from sim.config import Vessel
from sim.dp.allocation.inverse import ActuatorModel, command
from sim.dp.allocation.params import AllocationParams, updated
from sim.interfaces import ActuatorCommand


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
    if not np.all(np.isfinite(t)):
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
        self.last_forces = u
        return self.command(u)

    def command(self, u) -> ActuatorCommand:
        """Inverse-map u to (ω, δ) within limits; τ is what that command really produces."""
        p = self.params
        omega, delta, sat, tau = command(self.model, u, p.inverse, p.newton_tol, p.newton_max_iter)
        return ActuatorCommand(omega=omega, delta=delta, saturated=sat, tau=tau)
