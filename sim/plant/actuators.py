"""Cybership II actuators: two stern propellers with Becker rudders and a bow tunnel thruster.

Order everywhere: omega = [port, starboard, bow] in rev/s, delta = [port, starboard] in rad.
Forward model (E.5)-(E.8), generalised force (7.5), power ∝ |ω|³ (Sec. 7.4.2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.config import Vessel
from sim.kernels import actuators as ka

NAMES = ("port", "starboard", "bow")


def thrust(omega, k_tp: float, k_tn: float):
    """Nominal thrust (E.5): k_Tp ω² ahead, k_Tn |ω| ω astern. Scalars or arrays."""
    if isinstance(omega, float | int):
        return (k_tp if omega >= 0.0 else k_tn) * abs(omega) * omega
    omega = np.asarray(omega, dtype=float)
    return np.where(omega >= 0.0, k_tp, k_tn) * np.abs(omega) * omega


def rudder_lift_drag(t, omega, delta, r):
    """Rudder lift and drag (E.6)-(E.7); zero when the propeller runs astern. Scalars or arrays."""
    if isinstance(omega, float | int):
        if omega < 0.0:
            return 0.0, 0.0
        ad = abs(delta)
        return (t * (1.0 + r.k_lw * omega) * (r.k_ld1 + r.k_ld2 * ad) * delta,
                t * (1.0 + r.k_dw * omega) * (r.k_dd1 * ad + r.k_dd2 * delta * delta))
    t, omega, delta = (np.asarray(a, dtype=float) for a in (t, omega, delta))
    ahead = omega >= 0.0
    lift = t * (1.0 + r.k_lw * omega) * (r.k_ld1 + r.k_ld2 * np.abs(delta)) * delta
    drag = t * (1.0 + r.k_dw * omega) * (r.k_dd1 * np.abs(delta) + r.k_dd2 * delta * delta)
    return np.where(ahead, lift, 0.0), np.where(ahead, drag, 0.0)


@dataclass(frozen=True)
class Geometry:
    """Actuator positions (l_x, l_y) in b, rows port/starboard/bow."""
    xy: np.ndarray

    @classmethod
    def of(cls, vessel: Vessel) -> Geometry:
        a = vessel.actuators
        return cls(np.array([a.port_xy, a.starboard_xy, (a.bow_x, 0.0)], dtype=float))


def forward_coefficients(vessel: Vessel) -> np.ndarray:
    """The forward map's coefficients in the order of sim/kernels/actuators.py."""
    a = vessel.actuators
    m, r = a.main, a.rudder
    return np.array([m.k_tp, m.k_tn, r.k_lw, r.k_ld1, r.k_ld2, r.k_dw, r.k_dd1, r.k_dd2, a.bow.k_tp, a.bow.k_tn])


def unit_forces(vessel: Vessel, omega, delta) -> np.ndarray:
    """Body force (F_x, F_y) of each actuator, shape (3, 2) (E.8), (D.52)."""
    return ka.unit_forces(_vec(omega), _vec(delta), forward_coefficients(vessel))


def forces_to_tau(xy, f) -> np.ndarray:
    """τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5)."""
    return ka.forces_to_tau(_vec(xy), _vec(f))


def _vec(v) -> np.ndarray:
    return np.ascontiguousarray(v, dtype=np.float64)


def actuator_forces(vessel: Vessel, omega, delta) -> np.ndarray:
    """Steady-state generalised force τ = [X, Y, N] of a command (ω, δ)."""
    return forces_to_tau(Geometry.of(vessel).xy, unit_forces(vessel, omega, delta))


def power_coefficients(vessel: Vessel) -> tuple[float, float, float]:
    """c_i in P_i = c_i |n_i|³ [W], c = 2π K_Q ρ d⁵ [A: K_Q]."""
    a = vessel.actuators
    cm = 2.0 * math.pi * vessel.rho * a.main.k_q * a.main.diameter ** 5
    return cm, cm, 2.0 * math.pi * vessel.rho * a.bow.k_q * a.bow.diameter ** 5


def shaft_power(vessel: Vessel, omega) -> np.ndarray:
    """Absolute shaft power [W] per actuator, ∝ |ω|³ (Sec. 7.4.2; docs/theory/vessel-and-environment.md §2.2)."""
    return np.asarray(power_coefficients(vessel)) * np.abs(np.asarray(omega, dtype=float)) ** 3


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
    are masks applied on top. The arithmetic is sim/kernels/actuators.py.
    """

    def __init__(self, vessel: Vessel, dt: float, ideal: bool = False):
        a = vessel.actuators
        self.vessel = vessel
        self.xy = Geometry.of(vessel).xy
        self.coeffs = forward_coefficients(vessel)
        self.pc = np.array(power_coefficients(vessel))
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
        s.omega, s.delta = ka.dynamics_step(s.omega, s.delta, s.omega_cmd, s.delta_cmd, self.tripped,
                                            self.rudder_stuck, self.decay, self.max_step)

    def forces(self) -> np.ndarray:
        """(F_x, F_y) per actuator, shape (3, 2), for the actual (ω, δ)."""
        return ka.unit_forces(self.state.omega, self.state.delta, self.coeffs)

    def tau(self) -> np.ndarray:
        return ka.generalised_force(self.state.omega, self.state.delta, self.coeffs, self.xy)

    def power(self) -> np.ndarray:
        return ka.shaft_power(self.state.omega, self.pc)
