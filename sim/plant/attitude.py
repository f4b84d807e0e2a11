"""Heave, roll and pitch for the 3D view (docs/theory/vessel-and-environment.md §4) [A].

Decoupled second-order modes: the LF part is driven by the thrust moments of (2.59)-(2.60),
τ4 = −z_bt τ2 and τ5 = z_bt τ1, against the linear restoring G of (C.46)-(C.69); WF heave,
roll and pitch from the wave elevation and slope are superposed. Integrated exactly (ZOH).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from sim.config import Vessel


def restoring(v: Vessel) -> tuple[float, float, float]:
    """Heave stiffness ρ g A_wp and roll/pitch stiffness ρ g V0 GM (C.65-C.67)."""
    h = v.hydrostatics
    v0 = v.rigid_body.mass / v.rho
    return v.rho * v.g * h.awp, v.rho * v.g * v0 * h.gm_t, v.rho * v.g * v0 * h.gm_l


def mode_matrices(inertia: float, stiffness: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of I ẍ + 2ζ√(I k) ẋ + k x = f."""
    c = 2.0 * zeta * math.sqrt(inertia * stiffness)
    a = np.array([[0.0, 1.0, 0.0], [-stiffness / inertia, -c / inertia, 1.0 / inertia], [0.0, 0.0, 0.0]])
    e = expm(a * dt)
    return e[:2, :2], e[:2, 2]


class Attitude:
    def __init__(self, vessel: Vessel, dt: float):
        h = vessel.hydrostatics
        self.z_bt = h.z_thrust
        k_heave, k_roll, k_pitch = restoring(vessel)
        m = vessel.rigid_body.mass + h.a33
        self.modes = [mode_matrices(m, k_heave, h.zeta, dt),
                      mode_matrices(h.ix, k_roll, h.zeta, dt),
                      mode_matrices(h.iy, k_pitch, h.zeta, dt)]
        self.roll_gain, self.pitch_gain = h.wave_roll_gain, h.wave_pitch_gain
        self._modes = [(tuple(map(tuple, p.tolist())), tuple(g.tolist())) for p, g in self.modes]
        self.lf = [0.0, 0.0, 0.0]      # LF heave [m], roll, pitch [rad]
        self.rates = [0.0, 0.0, 0.0]
        self.wf = (0.0, 0.0, 0.0)

    def step(self, tau_thr, elevation: float, slope: float, wave_rel_dir: float) -> None:
        forcing = (0.0, -self.z_bt * tau_thr[1], self.z_bt * tau_thr[0])
        for i, (((a, b), (c, d)), (g0, g1)) in enumerate(self._modes):
            x, xd = self.lf[i], self.rates[i]
            self.lf[i] = a * x + b * xd + g0 * forcing[i]
            self.rates[i] = c * x + d * xd + g1 * forcing[i]
        self.wf = (-elevation,                       # z is down: a crest lifts the hull
                   self.roll_gain * slope * math.sin(wave_rel_dir),
                   -self.pitch_gain * slope * math.cos(wave_rel_dir))

    @property
    def heave(self) -> float:
        return self.lf[0] + self.wf[0]

    @property
    def roll(self) -> float:
        return self.lf[1] + self.wf[1]

    @property
    def pitch(self) -> float:
        return self.lf[2] + self.wf[2]
