"""Cybership II actuators: two stern propellers with Becker rudders and a bow tunnel thruster.

Order everywhere: omega = [port, starboard, bow] in rev/s, delta = [port, starboard] in rad.
Forward model (E.5)-(E.8), generalised force (7.5), power ∝ |ω|³ (L2835).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.config import Vessel

NAMES = ("port", "starboard", "bow")


def thrust(omega, k_tp: float, k_tn: float):
    """Nominal thrust (E.5): k_Tp ω² ahead, k_Tn |ω| ω astern."""
    omega = np.asarray(omega, dtype=float)
    return np.where(omega >= 0.0, k_tp, k_tn) * np.abs(omega) * omega


def rudder_lift_drag(t, omega, delta, r) -> tuple[np.ndarray, np.ndarray]:
    """Rudder lift and drag (E.6)-(E.7); zero when the propeller runs astern."""
    t = np.asarray(t, dtype=float)
    omega = np.asarray(omega, dtype=float)
    delta = np.asarray(delta, dtype=float)
    ahead = omega >= 0.0
    lift = t * (1.0 + r.k_lw * omega) * (r.k_ld1 + r.k_ld2 * np.abs(delta)) * delta
    drag = t * (1.0 + r.k_dw * omega) * (r.k_dd1 * np.abs(delta) + r.k_dd2 * delta * delta)
    return np.where(ahead, lift, 0.0), np.where(ahead, drag, 0.0)


@dataclass(frozen=True)
class Geometry:
    """Actuator positions (l_x, l_y) in b, rows port/starboard/bow."""
    xy: np.ndarray

    @classmethod
    def of(cls, vessel: Vessel) -> "Geometry":
        a = vessel.actuators
        return cls(np.array([a.port_xy, a.starboard_xy, (a.bow_x, 0.0)], dtype=float))


def unit_forces(vessel: Vessel, omega, delta) -> np.ndarray:
    """Body force (F_x, F_y) of each actuator, shape (3, 2) (E.8), (D.52)."""
    a = vessel.actuators
    omega = np.asarray(omega, dtype=float)
    delta = np.asarray(delta, dtype=float)
    t_main = thrust(omega[:2], a.main.k_tp, a.main.k_tn)
    lift, drag = rudder_lift_drag(t_main, omega[:2], delta, a.rudder)
    t_bow = float(thrust(omega[2], a.bow.k_tp, a.bow.k_tn))
    return np.array([[t_main[0] - drag[0], lift[0]],
                     [t_main[1] - drag[1], lift[1]],
                     [0.0, t_bow]])


def forces_to_tau(xy: np.ndarray, f: np.ndarray) -> np.ndarray:
    """τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5)."""
    return np.array([f[:, 0].sum(), f[:, 1].sum(), float(np.sum(xy[:, 0] * f[:, 1] - xy[:, 1] * f[:, 0]))])


def actuator_forces(vessel: Vessel, omega, delta) -> np.ndarray:
    """Steady-state generalised force τ = [X, Y, N] of a command (ω, δ)."""
    return forces_to_tau(Geometry.of(vessel).xy, unit_forces(vessel, omega, delta))


def shaft_power(vessel: Vessel, omega) -> np.ndarray:
    """Absolute shaft power [W] per actuator, P = 2π K_Q ρ d⁵ |n|³ (∝ ω³, L2835) [A: K_Q]."""
    a = vessel.actuators
    omega = np.abs(np.asarray(omega, dtype=float))
    c = np.array([a.main.k_q * a.main.diameter ** 5] * 2 + [a.bow.k_q * a.bow.diameter ** 5])
    return 2.0 * math.pi * vessel.rho * c * omega ** 3


def omega_limits(vessel: Vessel) -> np.ndarray:
    a = vessel.actuators
    return np.array([a.main.omega_max, a.main.omega_max, a.bow.omega_max])


def delta_limit(vessel: Vessel) -> float:
    return math.radians(vessel.actuators.rudder.delta_max_deg)


@dataclass
class ActuatorState:
    """Actual shaft speeds and rudder angles, with their commands."""
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    delta: np.ndarray = field(default_factory=lambda: np.zeros(2))
    omega_cmd: np.ndarray = field(default_factory=lambda: np.zeros(3))
    delta_cmd: np.ndarray = field(default_factory=lambda: np.zeros(2))


class ActuatorDynamics:
    """First-order shaft-speed lag and rate-limited rudders, integrated exactly over one step (ZOH).

    Commands are clamped to the shaft-speed and rudder-angle limits; faults (trip, stuck rudder)
    are masks applied on top.
    """

    def __init__(self, vessel: Vessel, dt: float, ideal: bool = False):
        a = vessel.actuators
        self.vessel = vessel
        self.xy = Geometry.of(vessel).xy
        self.omega_max = omega_limits(vessel)
        self.delta_max = delta_limit(vessel)
        tc = np.array([a.main.time_constant, a.main.time_constant, a.bow.time_constant])
        self.decay = np.where((tc > 0) & (not ideal), np.exp(-dt / np.maximum(tc, 1e-12)), 0.0)
        rate = math.radians(a.rudder.rate_max_deg)
        self.max_step = rate * dt if (rate > 0 and not ideal) else math.inf
        self.state = ActuatorState()
        self.tripped = np.zeros(3, dtype=bool)     # fault hook: thruster trip -> ω command 0
        self.rudder_stuck = np.zeros(2, dtype=bool)  # fault hook: rudder holds its angle

    def command(self, omega, delta) -> None:
        s = self.state
        s.omega_cmd = np.clip(np.asarray(omega, dtype=float), -self.omega_max, self.omega_max)
        s.delta_cmd = np.clip(np.asarray(delta, dtype=float), -self.delta_max, self.delta_max)

    def step(self) -> None:
        s = self.state
        target = np.where(self.tripped, 0.0, s.omega_cmd)
        s.omega = target + (s.omega - target) * self.decay
        d_target = np.where(self.rudder_stuck, s.delta, s.delta_cmd)
        s.delta = s.delta + np.clip(d_target - s.delta, -self.max_step, self.max_step)

    def forces(self) -> np.ndarray:
        return unit_forces(self.vessel, self.state.omega, self.state.delta)

    def tau(self) -> np.ndarray:
        return forces_to_tau(self.xy, self.forces())
