"""Normalised power and energy as the thesis reports them (Sec. 7.4.2;
docs/theory/allocation.md §6).

Absorbed power ∝ |ω|³ with constant efficiency, so only ratios are meaningful:
    P̄_i(t) = (|ω_i(t)| / ω_ref,i)³,   E_i = ∫ P̄_i dt (trapezoid rule) [s].
The loop's absolute power in W is sim.actuators.shaft_power.
"""
from __future__ import annotations

import numpy as np

from sim.config import Vessel
from sim.plant.actuators import NAMES, omega_limits


def omega_ref(vessel: Vessel) -> np.ndarray:
    """Default ω_ref: the configured ω_max per actuator; ratios do not depend on it."""
    return omega_limits(vessel)


def normalised_power(omega, ref) -> np.ndarray:
    """P̄ = (|ω| / ω_ref)³, elementwise; omega (..., 3) or any shape broadcasting with ref."""
    return (np.abs(np.asarray(omega, dtype=float)) / np.asarray(ref, dtype=float)) ** 3


def energy(t, p) -> np.ndarray:
    """E = ∫ p dt along axis 0 by the trapezoid rule; t (k,), p (k, ...)."""
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    if len(t) < 2:
        return np.zeros(p.shape[1:])
    return np.trapezoid(p, t, axis=0)


def power_summary(t, omega, ref) -> dict:
    """Peak P̄ and energy per actuator (port, starboard, bow), the mains' sum, and the total."""
    p = normalised_power(omega, ref)
    e = energy(t, p)
    mains = p[:, 0] + p[:, 1]
    out = {"peak_power": {n: float(p[:, i].max()) for i, n in enumerate(NAMES)},
           "energy": {n: float(e[i]) for i, n in enumerate(NAMES)}}
    out["peak_power"]["mains"] = float(mains.max())
    out["energy"]["mains"] = float(e[0] + e[1])
    out["energy"]["total"] = float(e.sum())
    return out
