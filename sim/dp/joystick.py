"""The joystick as DP operators know it (docs/theory/controller.md, "Joystick").

Surge and sway deflections ask for a share of the thrust capacity per axis. The yaw axis asks,
by default, for a rate of turn: r_c = yaw · rot_limit, slewed at the reference model's
yaw-acceleration limit, held by

    τ_N = D₃₃ r_c + K_r (r_c − r̂),   K_r = M₃₃ ω_b − D₃₃ (≥ 0)

so the yaw loop M₃₃ ṙ = −D₃₃ r + τ_N has its pole at −ω_b (the Munk moment and the other
Coriolis terms are disturbances it rejects). There is no M₃₃ ṙ_c feed-forward: the slew limit
already shapes r_c, and a feed-forward would step the moment whenever the stick moves.
With `yaw_mode = "moment"` the yaw axis is a raw share of the yaw capacity, as before. In rate
mode a centred stick means "stop turning", not "no moment".
"""
from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from sim.config import F


class JoystickGains(BaseModel):
    """Live-tunable joystick settings (unit, default, allowed range in the schema)."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    yaw_mode: Literal["rate", "moment"] = Field(
        "rate", description="'rate': the yaw axis commands a rate of turn; 'moment': a share of the yaw capacity")
    rot_limit_deg: float = F(10.0, 0.5, 90.0, "deg/s", "rate of turn at full yaw deflection (model scale)")
    rate_bandwidth: float = F(1.0, 0.1, 5.0, "rad/s", "bandwidth ω_b of the rate-of-turn loop")
    rot_accel_deg: float = F(20.0, 0.05, 360.0, "deg/s^2", "how fast the commanded rate of turn may change")


class RateOfTurn:
    """The commanded rate of turn and the yaw moment that holds it."""

    def __init__(self, m33: float, d33: float, gains: JoystickGains | None = None):
        self.m33, self.d33 = float(m33), float(d33)
        self.gains = gains or JoystickGains()
        self.r_c = 0.0          # commanded rate of turn [rad/s] after the slew limit

    def reset(self, r: float) -> None:
        """Start from the present rate (bumpless entry into Joystick)."""
        self.r_c = float(r)

    def target(self, yaw: float) -> float:
        return yaw * math.radians(self.gains.rot_limit_deg)

    def moment(self, yaw: float, r_hat: float, h: float, capacity: float) -> float:
        """τ_N for stick deflection `yaw` ∈ [−1, 1] and estimated rate r̂, one control period h."""
        g = self.gains
        step = math.radians(g.rot_accel_deg) * h
        new = min(max(self.target(yaw), self.r_c - step), self.r_c + step)
        self.r_c = new
        k_r = max(self.m33 * g.rate_bandwidth - self.d33, 0.0)
        tau = self.d33 * self.r_c + k_r * (self.r_c - r_hat)
        return min(max(tau, -capacity), capacity)
