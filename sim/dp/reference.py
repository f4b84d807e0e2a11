"""Third-order reference model per DOF with velocity and acceleration limits (docs/theory/controller.md §2).

    η_d⃛ + (2ζ_r+1)ω_r η̈_d + (2ζ_r+1)ω_r² η̇_d + ω_r³ η_d = ω_r³ η_sp

fed by the operator setpoint η_sp (Earth frame). Outputs η_d, η̇_d, η̈_d (Earth frame) and, through
the centre-of-rotation relations (5.8)-(5.10), the vessel-origin η_d, ν_d, ν̇_d in the d-frame.
The heading error to the setpoint is wrapped, so a heading change always goes the short way.
"""
from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sim.frames import S, rot, wrap  # noqa: F401 (re-exported for callers)


def _f(default, lo, hi, unit, desc):
    return Field(default, ge=lo, le=hi, description=desc, json_schema_extra={"unit": unit})


class ReferenceGains(BaseModel):
    """Reference-model parameters (model scale defaults, docs/theory/controller.md §2)."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    enabled: bool = Field(True, description="smooth setpoint changes; off = raw steps (thesis Ch. 7)")
    omega_x: float = _f(0.4, 0.01, 5.0, "rad/s", "surge/North natural frequency ω_r")
    omega_y: float = _f(0.3, 0.01, 5.0, "rad/s", "sway/East natural frequency ω_r")
    omega_psi: float = _f(0.3, 0.01, 5.0, "rad/s", "heading natural frequency ω_r")
    zeta: float = _f(1.0, 0.5, 2.0, "-", "relative damping ζ_r")
    v_max_x: float = _f(0.10, 0.001, 5.0, "m/s", "North velocity limit")
    v_max_y: float = _f(0.10, 0.001, 5.0, "m/s", "East velocity limit")
    r_max_deg: float = _f(10.0, 0.1, 90.0, "deg/s", "yaw-rate limit")
    a_max_x: float = _f(0.05, 0.001, 5.0, "m/s^2", "North acceleration limit")
    a_max_y: float = _f(0.05, 0.001, 5.0, "m/s^2", "East acceleration limit")
    rdot_max_deg: float = _f(5.0, 0.01, 90.0, "deg/s^2", "yaw-acceleration limit")
    cor_x: float = _f(0.0, -100.0, 100.0, "m", "centre of rotation x_br in b (5.8)")
    cor_y: float = _f(0.0, -100.0, 100.0, "m", "centre of rotation y_br in b (5.8)")

    @property
    def omega(self) -> np.ndarray:
        return np.array([self.omega_x, self.omega_y, self.omega_psi])

    @property
    def v_max(self) -> np.ndarray:
        return np.array([self.v_max_x, self.v_max_y, math.radians(self.r_max_deg)])

    @property
    def a_max(self) -> np.ndarray:
        return np.array([self.a_max_x, self.a_max_y, math.radians(self.rdot_max_deg)])

    @property
    def cor(self) -> np.ndarray:
        return np.array([self.cor_x, self.cor_y, 0.0])


class ReferenceModel:
    """States per DOF (position, velocity, acceleration) of the COR trajectory η_dr (Earth frame)."""

    def __init__(self, gains: ReferenceGains | None = None):
        self.gains = gains or ReferenceGains()
        self.pos = np.zeros(3)       # η_dr; heading kept continuous (unwrapped)
        self.vel = np.zeros(3)
        self.acc = np.zeros(3)
        self.setpoint = np.zeros(3)  # η_sp of the COR (heading wrapped)
        self.brake: tuple | None = None        # deceleration beyond the velocity limits (default a_max)
        self.brake_ramp: tuple | None = None   # [s] time to reach it (default 1/ω_r)

    @property
    def bypass(self) -> bool:
        """Raw setpoint steps (thesis Ch. 7), no smoothing."""
        return not self.gains.enabled

    def set_gains(self, values: dict) -> ReferenceGains:
        self.gains = ReferenceGains.model_validate({**self.gains.model_dump(), **values})
        return self.gains

    def reset(self, eta: np.ndarray, eta_dot: np.ndarray | None = None, eta_ddot: np.ndarray | None = None,
              keep_speed: bool = False) -> None:
        """Start at the vessel-origin state η (Earth frame) with η̇ (default 0), setpoint = there.

        With `keep_speed` a velocity beyond the limits is kept; `step` then brakes it at `brake`
        down to the limit instead of cutting it at once (entering DP at speed)."""
        eta = np.asarray(eta, dtype=float)
        self.pos = eta + rot(eta[2]) @ self.gains.cor       # COR position (5.8) inverted
        v_max, a_max = self.gains.v_max, self.gains.a_max
        v = np.zeros(3) if eta_dot is None else np.asarray(eta_dot, float)
        self.vel = v.copy() if keep_speed else np.clip(v, -v_max, v_max)
        self.acc = np.zeros(3) if eta_ddot is None else np.clip(np.asarray(eta_ddot, float), -a_max, a_max)
        self.setpoint = self.pos.copy()
        self.setpoint[2] = wrap(self.setpoint[2])

    def set_setpoint(self, north: float, east: float, heading: float) -> None:
        """Setpoint of the vessel origin (Earth frame); the COR setpoint follows from (5.8)."""
        sp = np.array([north, east, heading], dtype=float) + rot(heading) @ self.gains.cor
        if not np.all(np.isfinite(sp)):
            raise ValueError("setpoint: north, east and heading must be finite numbers")
        sp[2] = wrap(sp[2])
        self.setpoint = sp

    def error(self) -> np.ndarray:
        e = self.setpoint - self.pos
        e[2] = wrap(e[2])                        # the short way round
        return e

    def step(self, h: float) -> None:
        """Advance one control period: semi-implicit Euler, a then v then η, each clamped.

        Clamping a holds the integration at the limit; when |v| is at its limit, a is not allowed
        to push it further (no wind-up of the acceleration state)."""
        if self.bypass:
            self.pos = self.pos + self.error()
            self.vel[:] = 0.0
            self.acc[:] = 0.0
            return
        g = self.gains
        pos, vel, acc = self.pos.tolist(), self.vel.tolist(), self.acc.tolist()
        sp = self.setpoint.tolist()
        e = [sp[0] - pos[0], sp[1] - pos[1], wrap(sp[2] - pos[2])]     # error(), the short way round
        # Per DOF on floats: this runs every control period and numpy costs ~1 µs per call on 3-vectors
        # (so the limits are read from the fields, not the array properties).
        z = g.zeta
        omega = (g.omega_x, g.omega_y, g.omega_psi)
        v_max = (g.v_max_x, g.v_max_y, math.radians(g.r_max_deg))
        a_max = (g.a_max_x, g.a_max_y, math.radians(g.rdot_max_deg))
        brake = a_max if self.brake is None else self.brake
        for i, (w, vmax, amax) in enumerate(zip(omega, v_max, a_max)):
            if abs(vel[i]) > vmax + 1e-12:
                # beyond the limit (entered at speed): brake down to it, whatever the error. The
                # deceleration ramps in over `brake_ramp` (default 1/ω_r) so the feed-forward M ν̇_d
                # does not step, and it is carried into the linear dynamics when the limit is reached.
                target = -math.copysign(brake[i], vel[i])
                ramp = brake[i] * h / (1.0 / w if self.brake_ramp is None else self.brake_ramp[i])
                a = min(max(target, acc[i] - ramp), acc[i] + ramp)
                v = vel[i] + h * a
                v = math.copysign(max(abs(v), vmax), vel[i]) if v * vel[i] > 0 else math.copysign(vmax, vel[i])
                pos[i] += h * v
                vel[i], acc[i] = v, a
                continue
            jerk = w ** 3 * e[i] - (2 * z + 1) * w ** 2 * vel[i] - (2 * z + 1) * w * acc[i]
            a = min(max(acc[i] + h * jerk, -amax), amax)
            if abs(vel[i]) >= vmax - 1e-12 and (a > 0) - (a < 0) == (vel[i] > 0) - (vel[i] < 0):
                a = 0.0
            v = min(max(vel[i] + h * a, -vmax), vmax)
            pos[i] += h * v
            vel[i], acc[i] = v, a
        self.pos, self.vel, self.acc = np.array(pos), np.array(vel), np.array(acc)

    def outputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vessel-origin η_d (Earth), ν_d and ν̇_d (d-frame), (5.8)-(5.10); heading wrapped."""
        eta_d, nu_d, nu_dot_d = self.outputs_floats()
        return np.array(eta_d), np.array(nu_d), np.array(nu_dot_d)

    def outputs_floats(self) -> tuple[list, list, list]:
        """`outputs` as lists of floats, for the controller every control period (no arrays to build)."""
        rx, ry = self.gains.cor_x, self.gains.cor_y
        x, y, psi_d = self.pos.tolist()
        vx, vy, r_d = self.vel.tolist()
        ax, ay, rdot_d = self.acc.tolist()
        c, s = math.cos(psi_d), math.sin(psi_d)
        # S r_br = [−r_y, r_x, 0], S v = [−v_y, v_x, 0]; Rᵀ a = [c a_x + s a_y, −s a_x + c a_y, a_ψ].
        eta_d = [x - (c * rx - s * ry), y - (s * rx + c * ry), wrap(psi_d)]       # (5.8)
        nu_d = [c * vx + s * vy + r_d * ry, -s * vx + c * vy - r_d * rx, r_d]    # (5.9)
        nu_dot_d = [c * ax + s * ay - r_d * (-c * vy + s * vx) + rdot_d * ry,     # (5.10)
                    -s * ax + c * ay - r_d * (s * vy + c * vx) - rdot_d * rx,
                    rdot_d]
        return eta_d, nu_d, nu_dot_d

    def snapshot(self) -> dict:
        eta_d, nu_d, nu_dot_d = self.outputs()
        return {"setpoint": self.setpoint.tolist(), "eta_d": eta_d.tolist(), "nu_d": nu_d.tolist(),
                "nu_dot_d": nu_dot_d.tolist(), "bypass": self.bypass}
