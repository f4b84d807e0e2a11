"""The DP control law (5.71) and its integrator (sim/dp/control.py synthesises the gains).

    τ̂ = −K_i Rᵀ(ψ) ξ − K_p Rᵀ(ψ) η_e − K_d ν_e − K_a a_f + D R_eᵀ ν_d + M (r_e Sᵀ R_eᵀ ν_d + R_eᵀ ν̇_d)

η_e = η̂ − η_d (heading wrapped), R_e = R(ψ_e), ν_e = ν̂ − R_eᵀ ν_d, r_e = r̂ − r_d; ξ̇ = η_e less
the back-calculation K_i⁻¹ (τ_sat − τ̂)/T_aw in Earth axes, frozen (in body axes) where K_i = 0.
"""
from __future__ import annotations

import math

import numpy as np

from sim.kernels import njit
from sim.kernels.vessel import mv3

TWO_PI = 2.0 * math.pi


@njit
def wrap(a):
    """Angle to [−π, π) (the convention of sim/frames.py)."""
    return (a + math.pi) % TWO_PI - math.pi


@njit
def body(c, s, v):
    """Rᵀ(ψ) v for c = cos ψ, s = sin ψ."""
    out = np.empty(3)
    out[0] = c * v[0] + s * v[1]
    out[1] = -s * v[0] + c * v[1]
    out[2] = v[2]
    return out


@njit
def earth(c, s, v):
    """R(ψ) v."""
    out = np.empty(3)
    out[0] = c * v[0] - s * v[1]
    out[1] = s * v[0] + c * v[1]
    out[2] = v[2]
    return out


@njit
def control_law(eta_hat, nu_hat, nu_dot_hat, eta_d, nu_d, nu_dot_d, xi, af, Kp, Kd, Ki, Ka, M, D):
    """τ̂ of (5.71). Returns (τ̂, η_e, ν̇_e = ν̇̂ − (r_e Sᵀ R_eᵀ ν_d + R_eᵀ ν̇_d))."""
    eta_e = eta_hat - eta_d
    eta_e[2] = wrap(eta_e[2])
    ce, se = math.cos(eta_e[2]), math.sin(eta_e[2])
    nu_d_b = body(ce, se, nu_d)                        # R_eᵀ ν_d
    nu_e = nu_hat - nu_d_b
    r_e = nu_hat[2] - nu_d[2]
    ax, ay = nu_dot_d[0], nu_dot_d[1]
    ff_acc = np.empty(3)                               # r_e Sᵀ R_eᵀ ν_d + R_eᵀ ν̇_d, Sᵀ x = [x₂, −x₁, 0]
    ff_acc[0] = r_e * nu_d_b[1] + ce * ax + se * ay
    ff_acc[1] = -r_e * nu_d_b[0] - se * ax + ce * ay
    ff_acc[2] = nu_dot_d[2]
    tau_rff = mv3(D, nu_d_b) + mv3(M, ff_acc)
    c, s = math.cos(eta_hat[2]), math.sin(eta_hat[2])
    f_i = -mv3(Ki, body(c, s, xi))
    ka_a = np.empty(3)
    for i in range(3):
        ka_a[i] = Ka[i, 0] * af[0] + Ka[i, 1] * af[1]
    tau = f_i - mv3(Kp, body(c, s, eta_e)) - mv3(Kd, nu_e) - ka_a + tau_rff
    return tau, eta_e, nu_dot_hat - ff_acc


@njit
def integrator_step(xi, eta_e, psi, tau, tau_sat, anti_windup, k_aw, Ki, free, h):
    """ξ⁺ = ξ + h ξ̇ with back-calculation (when `anti_windup`), frozen in body axes where not `free`.
    Returns (ξ⁺, the integral force −K_i Rᵀ ξ⁺)."""
    c, s = math.cos(psi), math.sin(psi)
    xi_dot = eta_e.copy()
    if anti_windup:
        e = np.empty(3)
        for i in range(3):
            e[i] = (1.0 / Ki[i, i] if Ki[i, i] > 0 else 0.0) * (tau_sat[i] - tau[i])
        xi_dot -= k_aw * earth(c, s, e)
    xb_dot = body(c, s, xi_dot)
    for i in range(3):
        if not free[i]:
            xb_dot[i] = 0.0
    xi_new = xi + h * earth(c, s, xb_dot)
    return xi_new, -mv3(Ki, body(c, s, xi_new))
