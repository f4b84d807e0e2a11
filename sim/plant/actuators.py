"""Cybership II actuators: two stern propellers with Becker rudders and a bow tunnel thruster.

Order everywhere: omega = [port, starboard, bow] in rev/s, delta = [port, starboard] in rad.
Forward model (E.5)-(E.8), generalised force (7.5), power ∝ |ω|³ (Sec. 7.4.2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.config import Vessel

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


def unit_forces(vessel: Vessel, omega, delta) -> np.ndarray:
    """Body force (F_x, F_y) of each actuator, shape (3, 2) (E.8), (D.52)."""
    return np.array(_unit_forces(vessel.actuators, *map(float, omega), *map(float, delta)))


def _unit_forces(a, w1: float, w2: float, w3: float, d1: float, d2: float) -> tuple:
    # Scalar arithmetic: this runs every physics step and is ~10× faster than numpy for 3 actuators.
    m, r = a.main, a.rudder
    t1, t2 = thrust(w1, m.k_tp, m.k_tn), thrust(w2, m.k_tp, m.k_tn)
    l1, dr1 = rudder_lift_drag(t1, w1, d1, r)
    l2, dr2 = rudder_lift_drag(t2, w2, d2, r)
    return ((t1 - dr1, l1), (t2 - dr2, l2), (0.0, thrust(w3, a.bow.k_tp, a.bow.k_tn)))


def forces_to_tau(xy, f) -> np.ndarray:
    """τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5)."""
    return np.array(_forces_to_tau(xy, f))


def _forces_to_tau(xy, f) -> tuple[float, float, float]:
    return (f[0][0] + f[1][0] + f[2][0], f[0][1] + f[1][1] + f[2][1],
            sum(xy[i][0] * f[i][1] - xy[i][1] * f[i][0] for i in range(3)))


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

    Commands are clamped to the shaft-speed and rudder-angle limits; faults (trip, thrust loss, runaway,
    stuck rudder) are masks applied on top: the lag still applies, so a runaway spins up with the shaft's time
    constant.
    """

    def __init__(self, vessel: Vessel, dt: float, ideal: bool = False):
        a = self._a = vessel.actuators     # the layout's view, read every step
        self.vessel = vessel
        self.xy = Geometry.of(vessel).xy
        self._xy = self.xy.tolist()
        self._pc = power_coefficients(vessel)
        self.omega_max = omega_limits(vessel)
        self.delta_max = delta_limit(vessel)
        tc = np.array([a.main.time_constant, a.main.time_constant, a.bow.time_constant])
        self.decay = np.where((tc > 0) & (not ideal), np.exp(-dt / np.maximum(tc, 1e-12)), 0.0)
        rate = math.radians(a.rudder.rate_max_deg)
        self.max_step = rate * dt if (rate > 0 and not ideal) else math.inf
        self._decay = self.decay.tolist()
        self.state = ActuatorState()
        self._cmd = ([0.0] * 3, [0.0] * 2)
        self._w, self._d = [0.0] * 3, [0.0] * 2
        self.tripped = np.zeros(3, dtype=bool)     # fault hook: thruster trip -> ω command 0
        self.rudder_stuck = np.zeros(2, dtype=bool)  # fault hook: rudder holds its angle
        self.fault_mode = ["none"] * 3               # per thruster: none | trip | loss | runaway
        self._speed_share = [1.0] * 3                # loss: ω reaches this share of its command
        self._runaway = [0.0] * 3                    # runaway: ω goes to ±ω_max whatever the command

    def set_fault(self, i: int, mode: str, magnitude: float = 0.0) -> None:
        """Thruster i: "trip" (stops; the drive reports it), "loss" (a share `magnitude` of the thrust lost: the
        shaft reaches √(1 − magnitude) of its commanded speed, thrust ∝ ω² (E.5)), "runaway" (full speed ahead,
        or astern for a negative magnitude), "none"."""
        self.fault_mode[i] = mode
        self.tripped[i] = mode == "trip"
        self._speed_share[i] = math.sqrt(max(0.0, 1.0 - magnitude)) if mode == "loss" else 1.0
        self._runaway[i] = (math.copysign(1.0, magnitude) if magnitude else 1.0) * float(self.omega_max[i]) \
            if mode == "runaway" else 0.0

    def command(self, omega, delta) -> None:
        # On floats, once per control period (np.clip costs several µs on 3 elements); min(max(x, lo), hi)
        # gives np.clip's values, NaN included.
        s = self.state
        w, d = np.asarray(omega, dtype=float).tolist(), np.asarray(delta, dtype=float).tolist()
        wm, dm = self.omega_max.tolist(), float(self.delta_max)
        w = [min(max(x, -m), m) for x, m in zip(w, wm)]
        d = [min(max(x, -dm), dm) for x in d]
        s.omega_cmd, s.delta_cmd = np.array(w), np.array(d)
        self._cmd = (w, d)

    def step(self) -> None:
        # Scalar loop: runs every physics step, several times faster than numpy on 3 elements.
        s = self.state
        w_cmd, d_cmd = self._cmd
        w, d = s.omega.tolist(), s.delta.tolist()
        for i in range(3):
            target = 0.0 if self.tripped[i] else w_cmd[i]
            if self._runaway[i]:
                target = self._runaway[i]
            elif self._speed_share[i] != 1.0:
                target *= self._speed_share[i]
            w[i] = target + (w[i] - target) * self._decay[i]
        lim = self.max_step
        for i in range(2):
            if not self.rudder_stuck[i]:
                d[i] += min(max(d_cmd[i] - d[i], -lim), lim)
        self._w, self._d = w, d
        s.omega, s.delta = np.array(w), np.array(d)   # arrays for readers; the loop uses the lists

    def forces(self) -> tuple:
        """(F_x, F_y) per actuator as plain floats, for the actual (ω, δ)."""
        return _unit_forces(self._a, *self._w, *self._d)

    def tau(self) -> tuple[float, float, float]:
        return _forces_to_tau(self._xy, _unit_forces(self._a, *self._w, *self._d))

    def power(self) -> tuple[float, float, float]:
        c, w = self._pc, self._w
        return c[0] * abs(w[0]) ** 3, c[1] * abs(w[1]) ** 3, c[2] * abs(w[2]) ** 3
