"""Ocean current: constant speed and direction plus slowly varying parts (2.69)-(2.72)."""
from __future__ import annotations

import math

import numpy as np

from sim.config import Current as CurrentConfig
from sim.plant.environment.markov import GaussMarkov


class Current:
    def __init__(self, cfg: CurrentConfig, dt: float, rng: np.random.Generator):
        self.dt = dt
        self._speed = GaussMarkov(cfg.variation_speed, cfg.variation_time, dt, rng)
        self._dir = GaussMarkov(math.radians(cfg.variation_direction_deg), cfg.variation_time, dt, rng)
        self.configure(cfg)

    def configure(self, cfg: CurrentConfig) -> None:
        self.cfg = cfg
        self._speed.configure(cfg.variation_speed, cfg.variation_time, self.dt)
        self._dir.configure(math.radians(cfg.variation_direction_deg), cfg.variation_time, self.dt)
        self._update()

    def _update(self) -> None:
        self.speed = max(0.0, self.cfg.speed + self._speed.value)
        self.direction = math.radians(self.cfg.direction_deg) + self._dir.value
        self.velocity_n = np.array([self.speed * math.cos(self.direction), self.speed * math.sin(self.direction)])

    def step(self) -> None:
        self._speed.step()
        self._dir.step()
        self._update()
