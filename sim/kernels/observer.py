"""One control period of Observer B (sim/dp/observer.py builds Φ, Γ and the input u').

With the measured heading ψ_y held over the period, the ZOH step is exact (4.66)-(4.67):

    z = T(ψ_y) x,   z⁺ = Φ z + Γ u',   x⁺ = Tᵀ(ψ_y) z⁺,   T = Diag(Rᵀ, …, Rᵀ, I)

where Rᵀ acts on each Earth-fixed N/E pair (`pairs`). The LF acceleration estimate in body axes
(docs/theory/observer.md §3.1): ν̇̂ = M⁻¹(−D ν̂ + b̂ + τ') + K_a a_f on surge and sway.
"""
from __future__ import annotations

from sim.kernels import njit
from sim.kernels.vessel import mv3


@njit
def rotate_pairs(x, c, s, pairs):
    """T(ψ) x: Rᵀ(ψ) on the N/E pairs, (c, s) = (cos ψ, sin ψ); Tᵀ(ψ) x with s → −s."""
    z = x.copy()
    for k in range(pairs.shape[0]):
        a, b = pairs[k, 0], pairs[k, 1]
        z[a] = c * x[a] + s * x[b]
        z[b] = -s * x[a] + c * x[b]
    return z


@njit
def step(x, u_in, c, s, Phi, Gam, pairs, M_inv, D, k_a, i_af, dr):
    """x⁺ = Tᵀ(Φ T x + Γ u') and ν̇̂ (the accelerometer filter stage read from z[i_af:i_af+2]); `dr` is
    the gyro assist's step on r̂ (sim/dp/observer.py), added to z⁺[32] before both.

    Returns (x⁺, z⁺, ν̇̂); z⁺ is the state in body axes (ν̂ = z⁺[30:33], b̂ = z⁺[15:18])."""
    z = Phi @ rotate_pairs(x, c, s, pairs) + Gam @ u_in
    z[32] += dr
    x_new = rotate_pairs(z, c, -s, pairs)
    nu = z[30:33]
    f = -mv3(D, nu) + z[15:18] + u_in[6:9]
    nu_dot = mv3(M_inv, f)
    nu_dot[0] += k_a * z[i_af]
    nu_dot[1] += k_a * z[i_af + 1]
    return x_new, z, nu_dot
