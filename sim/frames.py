"""Frames and angles shared by the observer, the reference model and the controller (2.65, 4.2)."""
from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
S = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])   # R' = r S R (4.2)


def wrap(a):
    """Angle to [−π, π)."""
    return (a + math.pi) % TWO_PI - math.pi


def rot(psi: float) -> np.ndarray:
    """R(ψ) (2.65)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def to_body(c: float, s: float, v) -> np.ndarray:
    """Rᵀ(ψ) v for c = cos ψ, s = sin ψ, on floats (the control period's hot path)."""
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


def to_earth(c: float, s: float, v) -> np.ndarray:
    """R(ψ) v."""
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
