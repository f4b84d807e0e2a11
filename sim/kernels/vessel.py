"""3-DOF vessel model (2.63)-(2.72) and its RK4 step (sim/plant/vessel.py builds the parameters).

    M ν̇ = τ − D_L ν_a − D_N(ν_r) ν_r − C_RB(ν) ν − C_A(ν_a) ν_a,   η̇ = R(ψ) ν

ν_r = ν − Rᵀ(ψ) v_c (2.70); ν_a = ν_r ("linear" current model) or ν (the thesis' strict (2.72)).
Parameters `p` = [m, x_G, X_u̇, Y_v̇, Y_ṙ, X_|u|u, Y_|v|v, N_|r|r] (the D_N entries as positive
coefficients), `flags` = [Coriolis, D_N, D_L on ν_r].
"""
from __future__ import annotations

import math

import numpy as np

from sim.kernels import njit


@njit
def mv3(A, x):
    """A x for 3×3 A, summed in index order (the same rounding as the scalar form)."""
    y = np.empty(3)
    for i in range(3):
        y[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]
    return y


@njit
def coriolis_force(nu, nu_a, p):
    """−C_RB(ν)ν − C_A(ν_a)ν_a (2.63): rigid body with x_G on ν (skew: no work), added mass (Munk) on ν_a."""
    m, xg, xud, yvd, yrd = p[0], p[1], p[2], p[3], p[4]
    u, v, r = nu[0], nu[1], nu[2]
    ua, va = nu_a[0], nu_a[1]
    a = m * (xg * r + v)
    b = yvd * va + yrd * r
    f = np.empty(3)
    f[0] = a * r - b * r
    f[1] = -m * u * r + xud * ua * r
    f[2] = -(a * u - m * u * v) - (-b * ua + xud * ua * va)
    return f


@njit
def nu_dot(x, tau, vc_n, M_inv, D, p, flags):
    """ν̇ = M⁻¹ (τ − D ν_a − D_N(ν_r) ν_r + Coriolis) for x = (N, E, ψ, u, v, r)."""
    psi = x[2]
    c, s = math.cos(psi), math.sin(psi)
    nu = x[3:6]
    nu_r = nu.copy()                         # ν_r = ν − Rᵀ(ψ) v_c (2.70); the current has no yaw
    nu_r[0] -= c * vc_n[0] + s * vc_n[1]
    nu_r[1] -= -s * vc_n[0] + c * vc_n[1]
    nu_a = nu_r if flags[2] else nu
    f = -mv3(D, nu_a)
    if flags[1]:
        for i in range(3):
            f[i] -= p[5 + i] * abs(nu_r[i]) * nu_r[i]
    if flags[0]:
        f += coriolis_force(nu, nu_a, p)
    f += tau
    return mv3(M_inv, f)


@njit
def rhs(x, tau, vc_n, M_inv, D, p, flags):
    """ẋ = [R(ψ) ν, ν̇]."""
    c, s = math.cos(x[2]), math.sin(x[2])
    dx = np.empty(6)
    dx[0] = c * x[3] - s * x[4]
    dx[1] = s * x[3] + c * x[4]
    dx[2] = x[5]
    dx[3:6] = nu_dot(x, tau, vc_n, M_inv, D, p, flags)
    return dx


@njit
def rk4(x, tau, vc_n, h, M_inv, D, p, flags):
    """One RK4 step with τ and the current held (ZOH). Returns (x⁺, ν̇ at the start, ν̇ at x⁺)."""
    k1 = rhs(x, tau, vc_n, M_inv, D, p, flags)
    k2 = rhs(x + (0.5 * h) * k1, tau, vc_n, M_inv, D, p, flags)
    k3 = rhs(x + (0.5 * h) * k2, tau, vc_n, M_inv, D, p, flags)
    k4 = rhs(x + h * k3, tau, vc_n, M_inv, D, p, flags)
    xn = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    return xn, k1[3:6].copy(), nu_dot(xn, tau, vc_n, M_inv, D, p, flags)
