"""Pseudo-inverse allocation without rudders: the baseline most simulators use.

Rudders held at δ = 0, so each main unit is a fixed surge thruster and the configuration is the
square 3×3 B₀ (columns u1x, u2x, u3 of B (7.10)-(7.12)); its pseudo-inverse is its inverse.
The shaft speeds are then saturated at ω_max by the inverse map (no redistribution).
The rudder method at α_max = 0 gives the same command (docs/theory/allocation.md §2).
"""
from __future__ import annotations

import numpy as np

from sim.dp.allocation.base import Allocator

COLS = (0, 2, 4)   # u1x, u2x, u3 in u = [u1x, u1y, u2x, u2y, u3]


class PinvAllocator(Allocator):
    method = "pinv"

    def _rebuild(self) -> None:
        # the columns of the thrusters in the allocation; with one out, B₀ is 3×2 and B₀⁺ its least-squares
        # inverse (docs/theory/allocation.md §9)
        self.cols = [c for c, ok in zip(COLS, self.available) if ok]
        self.B0pinv = np.linalg.pinv(self.B[:, self.cols]) if self.cols else np.zeros((0, 3))

    def allocate_forces(self, tau: np.ndarray) -> np.ndarray:
        u = np.zeros(5)
        u[self.cols] = self.B0pinv @ tau
        return u
