"""First-order Gauss-Markov process, discretised exactly for a fixed step."""
from __future__ import annotations

import math

import numpy as np


class GaussMarkov:
    """x' = -x/T + w, stationary std sigma; x_{k+1} = a x_k + sigma sqrt(1 - a²) n_k."""

    def __init__(self, sigma: float, time_constant: float, dt: float, rng: np.random.Generator):
        self.rng = rng
        self.value = 0.0
        self.configure(sigma, time_constant, dt)

    def configure(self, sigma: float, time_constant: float, dt: float) -> None:
        self.sigma = sigma
        self.a = math.exp(-dt / time_constant)
        self.b = sigma * math.sqrt(1.0 - self.a * self.a)
        if sigma == 0.0:
            self.value = 0.0

    def step(self) -> float:
        if self.sigma > 0.0:
            self.value = self.a * self.value + self.b * self.rng.standard_normal()
        return self.value
