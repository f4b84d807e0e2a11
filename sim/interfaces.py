"""The small data types that pass between sensors, the DP system (GNC) and the loop."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class Sample:
    """One redundant sensor's latest sample as the DP system sees it (sim/dp/references.py)."""
    name: str                     # sim.names.SENSOR_NAMES
    value: tuple                  # position (N, E) [m] | heading (ψ,) [rad] | wind (speed [m/s], direction [rad])
    valid: bool
    new: bool                     # a new sample since the last control instant
    age: float = 0.0              # [s] since it was taken


@dataclass
class Measurements:
    """What the GNC sees at a control instant (latest samples, held between updates)."""
    t: float
    position: np.ndarray          # (2,) N, E [m]
    position_valid: bool
    position_new: bool
    heading: float                # [rad]
    heading_valid: bool
    heading_new: bool
    accel: np.ndarray             # (3,) specific force in b [m/s^2], gravity included (3.16)
    accel_comp: np.ndarray        # (3,) gravity-compensated acceleration in b [m/s^2] (3.29)
    gyro: np.ndarray              # (3,) p, q, r [rad/s]
    imu_valid: bool
    position_age: float = 0.0     # [s] since the held position sample was taken
    heading_age: float = 0.0      # [s] since the held heading sample was taken
    wind_speed: float = 0.0       # [m/s] anemometer, true wind
    wind_direction: float = 0.0   # [rad] the direction the wind blows toward
    wind_valid: bool = False
    # Every redundant sensor (the first of each kind included), pooled by sim/dp/references.py into the fields
    # above; empty when the loop fills only those.
    position_refs: tuple = ()     # Sample per position reference
    gyros: tuple = ()             # Sample per gyrocompass
    winds: tuple = ()             # Sample per anemometer
    # Thruster feedback (sim/dp/thrusters.py): actual shaft speeds [rev/s], rudder angles [rad], ready signals.
    omega_fb: tuple | None = None
    delta_fb: tuple | None = None
    alpha_fb: tuple | None = None     # azimuth angles [rad], the drives' feedback
    ready: tuple | None = None


@dataclass
class ActuatorCommand:
    omega: np.ndarray       # rev/s, one per thruster in the layout's order (Cybership II: port, starboard, bow)
    delta: np.ndarray       # rad, one per rudder (Cybership II: port, starboard)
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype=bool))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(3))   # steady-state τ of this command
    alpha: np.ndarray = field(default_factory=lambda: np.zeros(0))  # rad, one per azimuth


class GNC(Protocol):
    def update(self, meas: Measurements, dt: float) -> ActuatorCommand | None: ...

    def snapshot(self) -> dict: ...
