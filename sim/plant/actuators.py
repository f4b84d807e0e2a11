"""The thrusters of a vessel's layout (its [[thrusters]] tables) as the plant sees them.

`ActuatorDynamics` steps any layout: tunnels, main propellers with or without a rudder, azimuths. Each
physics step is one compiled kernel (`_step`) over the units: shaft-speed lag, rudder rate and azimuth slew
limits, then each unit's force, the generalised force τ (7.5) and the shaft power ∝ |ω|³ (Sec. 7.4.2).
Order everywhere: ω in the layout's order [rev/s]; δ over the units that have a rudder, in that order [rad];
α over the azimuths [rad]. Forward model (E.5)-(E.8).

The functions above the class are Cybership II's three-actuator maps (`Vessel.actuators`), which the
allocators and the inverse map use.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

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
    """Actual shaft speeds, rudder angles and azimuth angles, with their commands (copies)."""
    omega: np.ndarray
    delta: np.ndarray
    omega_cmd: np.ndarray
    delta_cmd: np.ndarray
    alpha: np.ndarray
    alpha_cmd: np.ndarray


# Columns of the kernel's parameter table P (one row per unit) and state table S.
(KTP, KTN, DECAY, DIRX, DIRY, PX, PY, PWR, HAS_RUDDER, KLW, KLD1, KLD2, KDW, KDD1, KDD2, RUDDER_STEP,
 IS_AZIMUTH, SLEW_STEP) = range(18)
W, W_CMD, D, D_CMD, ALPHA, ALPHA_CMD, TRIPPED, SHARE, RUNAWAY, STUCK = range(10)


@njit(cache=True)
def _wrap(a):
    """a in [−π, π), the convention of sim.frames.wrap, compiled."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _step(P, S, out):
    """One physics step of every unit, in place: S (state) advances, out[i] = (F_x, F_y, P_shaft).
    Returns τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5)."""
    X = Y = N = 0.0
    for i in range(P.shape[0]):
        # shaft: first-order lag toward the command, exact over the step (ZOH); faults mask the target
        target = 0.0 if S[i, TRIPPED] != 0.0 else S[i, W_CMD]
        if S[i, RUNAWAY] != 0.0:
            target = S[i, RUNAWAY]
        elif S[i, SHARE] != 1.0:
            target *= S[i, SHARE]
        w = target + (S[i, W] - target) * P[i, DECAY]
        S[i, W] = w
        t = (P[i, KTP] if w >= 0.0 else P[i, KTN]) * abs(w) * w          # (E.5)
        if P[i, HAS_RUDDER] != 0.0:
            if S[i, STUCK] == 0.0:
                lim = P[i, RUDDER_STEP]
                S[i, D] += min(max(S[i, D_CMD] - S[i, D], -lim), lim)
            d = S[i, D]
            lift = drag = 0.0
            if w >= 0.0:                                                  # (E.6)-(E.7); none astern
                ad = abs(d)
                lift = t * (1.0 + P[i, KLW] * w) * (P[i, KLD1] + P[i, KLD2] * ad) * d
                drag = t * (1.0 + P[i, KDW] * w) * (P[i, KDD1] * ad + P[i, KDD2] * d * d)
            fx, fy = t - drag, lift
        elif P[i, IS_AZIMUTH] != 0.0:
            err = _wrap(S[i, ALPHA_CMD] - S[i, ALPHA])      # the shorter way round
            lim = P[i, SLEW_STEP]
            a = _wrap(S[i, ALPHA] + min(max(err, -lim), lim))
            S[i, ALPHA] = a
            fx, fy = t * math.cos(a), t * math.sin(a)
        else:
            fx, fy = t * P[i, DIRX], t * P[i, DIRY]
        out[i, 0], out[i, 1], out[i, 2] = fx, fy, P[i, PWR] * abs(w) ** 3.0
        X += fx
        Y += fy
        N += P[i, PX] * fy - P[i, PY] * fx
    return X, Y, N


def _direction(deg: float) -> tuple[float, float]:
    """(cos, sin) of a tunnel's direction, exact at multiples of 90° (a 90° tunnel gives no surge force)."""
    quarter = deg / 90.0
    if quarter == round(quarter):
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(round(quarter)) % 4]
    return math.cos(math.radians(deg)), math.sin(math.radians(deg))


class ActuatorDynamics:
    """First-order shaft-speed lags, rate-limited rudders and slew-limited azimuths, stepped exactly (ZOH).

    Commands are clamped to each unit's shaft-speed and rudder-angle limits; faults (trip, thrust loss,
    runaway, stuck rudder) are masks applied on top: the lag still applies, so a runaway spins up with the
    shaft's time constant.
    """

    def __init__(self, vessel: Vessel, dt: float, ideal: bool = False):
        units = vessel.thrusters
        self.vessel = vessel
        self.names = tuple(t.name for t in units)
        self.rudders = tuple(i for i, t in enumerate(units) if getattr(t, "rudder", None) is not None)
        self.azimuths = tuple(i for i, t in enumerate(units) if t.type == "azimuth")
        n = len(units)
        P = np.zeros((n, 18))
        for i, t in enumerate(units):
            P[i, KTP], P[i, KTN] = t.k_tp, t.k_tn
            P[i, DECAY] = math.exp(-dt / t.time_constant) if (t.time_constant > 0 and not ideal) else 0.0
            P[i, DIRX], P[i, DIRY] = _direction(getattr(t, "direction_deg", 0.0))
            P[i, PX], P[i, PY] = t.position
            P[i, PWR] = 2.0 * math.pi * vessel.rho * t.k_q * t.diameter ** 5
            r = getattr(t, "rudder", None)
            if r is not None:
                rate = math.radians(r.rate_max_deg)
                P[i, HAS_RUDDER] = 1.0
                P[i, KLW:KDD2 + 1] = r.k_lw, r.k_ld1, r.k_ld2, r.k_dw, r.k_dd1, r.k_dd2
                P[i, RUDDER_STEP] = rate * dt if (rate > 0 and not ideal) else math.inf
            if t.type == "azimuth":
                P[i, IS_AZIMUTH] = 1.0
                P[i, SLEW_STEP] = math.inf if ideal else math.radians(t.slew_rate_deg) * dt
        self.P = P
        self.S = np.zeros((n, 10))
        self.S[:, SHARE] = 1.0
        self.out = np.zeros((n, 3))
        self.omega_max = np.array([t.omega_max for t in units])
        self.delta_max = np.array([math.radians(units[i].rudder.delta_max_deg) for i in self.rudders])
        self.fault_mode = ["none"] * n               # per thruster: none | trip | loss | runaway
        self._tau = (0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ faults
    @property
    def tripped(self) -> np.ndarray:
        return self.S[:, TRIPPED] != 0.0

    @property
    def ready(self) -> tuple[bool, ...]:
        """Each drive's ready signal: not tripped."""
        return tuple((self.S[:, TRIPPED] == 0.0).tolist())

    @property
    def rudder_stuck(self) -> np.ndarray:
        return self.S[list(self.rudders), STUCK] != 0.0

    def set_rudder_stuck(self, j: int, stuck: bool) -> None:
        """Rudder j (of the units with rudders) holds its angle, or follows its command again."""
        self.S[self.rudders[j], STUCK] = float(stuck)

    def set_fault(self, i: int, mode: str, magnitude: float = 0.0) -> None:
        """Thruster i: "trip" (stops; the drive reports it), "loss" (a share `magnitude` of the thrust lost: the
        shaft reaches √(1 − magnitude) of its commanded speed, thrust ∝ ω² (E.5)), "runaway" (full speed ahead,
        or astern for a negative magnitude), "none"."""
        self.fault_mode[i] = mode
        self.S[i, TRIPPED] = float(mode == "trip")
        self.S[i, SHARE] = math.sqrt(max(0.0, 1.0 - magnitude)) if mode == "loss" else 1.0
        self.S[i, RUNAWAY] = (math.copysign(1.0, magnitude) if magnitude else 1.0) * float(self.omega_max[i]) \
            if mode == "runaway" else 0.0

    # ------------------------------------------------------------------ loop
    def command(self, omega, delta, alpha=()) -> None:
        """Shaft speeds (every unit), rudder angles (every rudder) and azimuth angles (every azimuth),
        clamped to the limits. NaN passes the clamp as in np.clip and is refused upstream."""
        w = np.asarray(omega, dtype=float)
        d = np.asarray(delta, dtype=float)
        S = self.S
        S[:, W_CMD] = np.minimum(np.maximum(w, -self.omega_max), self.omega_max)
        if self.rudders:
            S[list(self.rudders), D_CMD] = np.minimum(np.maximum(d, -self.delta_max), self.delta_max)
        if self.azimuths and len(alpha):
            S[list(self.azimuths), ALPHA_CMD] = np.asarray(alpha, dtype=float)

    def step(self) -> tuple[float, float, float]:
        """Advance one physics step; returns τ of the new state (also `tau()`)."""
        self._tau = _step(self.P, self.S, self.out)
        return self._tau

    def tau(self) -> tuple[float, float, float]:
        return self._tau

    def forces(self) -> np.ndarray:
        """(F_x, F_y) per unit [N], for the actual state after the last step."""
        return self.out[:, :2].copy()

    def power(self) -> tuple:
        """Shaft power per unit [W] after the last step."""
        return tuple(self.out[:, 2].tolist())

    @property
    def state(self) -> ActuatorState:
        S, r, z = self.S, list(self.rudders), list(self.azimuths)
        return ActuatorState(S[:, W].copy(), S[r, D].copy(), S[:, W_CMD].copy(), S[r, D_CMD].copy(),
                             S[z, ALPHA].copy(), S[z, ALPHA_CMD].copy())

    @property
    def feedback(self) -> tuple[tuple, tuple]:
        """(ω, δ) as the drives report them."""
        S = self.S
        return tuple(S[:, W].tolist()), tuple(S[list(self.rudders), D].tolist())
