"""Cybership II actuators (sim/plant/actuators.py builds the coefficients).

Forward map (E.5)-(E.8): thrust T = k_Tp ω² ahead, k_Tn |ω| ω astern; rudder lift and drag
L = T (1 + k_Lω ω)(k_L1 + k_L2 |δ|) δ, D = T (1 + k_Dω ω)(k_D1 |δ| + k_D2 δ²) (zero astern);
unit forces F_i = (T_i − D_i, L_i) for the mains, (0, T_3) for the bow; τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5).
Coefficients `c` = [k_Tp, k_Tn, k_Lω, k_L1, k_L2, k_Dω, k_D1, k_D2, bow k_Tp, bow k_Tn].
"""
from __future__ import annotations

import numpy as np

from sim.kernels import njit


@njit
def thrust(omega, k_tp, k_tn):
    """(E.5)."""
    return (k_tp if omega >= 0.0 else k_tn) * abs(omega) * omega


@njit
def unit_forces(omega, delta, c):
    """F (3, 2): body force (F_x, F_y) of each actuator (E.8), (D.52)."""
    F = np.zeros((3, 2))
    for i in range(2):
        t = thrust(omega[i], c[0], c[1])
        lift = drag = 0.0
        if omega[i] >= 0.0:                   # (E.6)-(E.7): no rudder force astern
            ad = abs(delta[i])
            lift = t * (1.0 + c[2] * omega[i]) * (c[3] + c[4] * ad) * delta[i]
            drag = t * (1.0 + c[5] * omega[i]) * (c[6] * ad + c[7] * delta[i] * delta[i])
        F[i, 0] = t - drag
        F[i, 1] = lift
    F[2, 1] = thrust(omega[2], c[8], c[9])
    return F


@njit
def forces_to_tau(xy, F):
    """τ = Σ_i [F_x, F_y, l_x F_y − l_y F_x] (7.5)."""
    tau = np.zeros(3)
    for i in range(3):
        tau[0] += F[i, 0]
        tau[1] += F[i, 1]
        tau[2] += xy[i, 0] * F[i, 1] - xy[i, 1] * F[i, 0]
    return tau


@njit
def generalised_force(omega, delta, c, xy):
    """τ of the actual (ω, δ): (E.8) then (7.5)."""
    return forces_to_tau(xy, unit_forces(omega, delta, c))


@njit
def dynamics_step(omega, delta, omega_cmd, delta_cmd, tripped, stuck, decay, max_step):
    """One step of the shaft-speed lag ω⁺ = ω_c + (ω − ω_c) e^{−h/T} (exact over the step, ZOH) and the
    rudder rate limit |δ⁺ − δ| ≤ δ̇_max h; a tripped thruster is commanded to 0, a stuck rudder holds."""
    w = np.empty(3)
    for i in range(3):
        target = 0.0 if tripped[i] else omega_cmd[i]
        w[i] = target + (omega[i] - target) * decay[i]
    d = delta.copy()
    for i in range(2):
        if not stuck[i]:
            d[i] += min(max(delta_cmd[i] - d[i], -max_step), max_step)
    return w, d


@njit
def shaft_power(omega, pc):
    """P_i = c_i |ω_i|³ [W] (Sec. 7.4.2)."""
    p = np.empty(3)
    for i in range(3):
        a = abs(omega[i])
        p[i] = pc[i] * (a * a * a)
    return p
