"""The small data types that pass between sensors, the DP system (GNC) and the loop."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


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


@dataclass
class ActuatorCommand:
    omega: np.ndarray                                   # (3,) rev/s: port, starboard, bow
    delta: np.ndarray                                   # (2,) rad: port, starboard
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype=bool))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(3))   # steady-state τ of this command


class GNC(Protocol):
    def update(self, meas: Measurements, dt: float) -> ActuatorCommand | None: ...

    def snapshot(self) -> dict: ...
