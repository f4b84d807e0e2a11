"""Wind load as a force model (2.73)-(2.78), mean speed plus Gauss-Markov gusts.

C-curves [A] (the thesis gives none): C_u = cx cos γ_r, C_v = cy sin γ_r, C_r = cn sin 2γ_r,
with γ_r the direction of the relative wind velocity in b (the direction it blows toward).
"""
from __future__ import annotations

import math

import numpy as np

from sim.config import Wind as WindConfig
from sim.plant.environment.markov import GaussMarkov


def wind_load(cfg: WindConfig, speed: float, direction: float, psi: float, u: float, v: float,
              length: float) -> tuple[float, float, float]:
    """τ_wind = ½ ρ_a [C_u A_T, C_v A_L, C_r A_L L] V_r² (2.78)."""
    ur = speed * math.cos(direction - psi) - u
    vr = speed * math.sin(direction - psi) - v
    vr2 = ur * ur + vr * vr
    if vr2 == 0.0:
        return 0.0, 0.0, 0.0
    gam = math.atan2(vr, ur)
    q = 0.5 * cfg.rho_air * vr2
    return (q * cfg.cx * math.cos(gam) * cfg.area_frontal,
            q * cfg.cy * math.sin(gam) * cfg.area_lateral,
            q * cfg.cn * math.sin(2.0 * gam) * cfg.area_lateral * length)


class Wind:
    def __init__(self, cfg: WindConfig, dt: float, rng: np.random.Generator, length: float):
        self.dt = dt
        self.length = length
        self._gust = GaussMarkov(cfg.gust_std, cfg.gust_time, dt, rng)
        self.configure(cfg)

    def configure(self, cfg: WindConfig) -> None:
        self.cfg = cfg
        self._gust.configure(cfg.gust_std, cfg.gust_time, self.dt)
        self.direction = math.radians(cfg.direction_deg)
        self.speed = max(0.0, cfg.speed + self._gust.value)

    def step(self) -> None:
        self.speed = max(0.0, self.cfg.speed + self._gust.step())

    def load(self, psi: float, u: float, v: float) -> tuple[float, float, float]:
        if self.speed == 0.0 and self.cfg.speed == 0.0:
            return 0.0, 0.0, 0.0
        return wind_load(self.cfg, self.speed, self.direction, psi, u, v, self.length)
