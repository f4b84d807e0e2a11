"""The wave sum (sim/plant/environment/waves.py): every wave quantity from one pass over the
components, with phasors z_k = e^{jθ_k}, θ_k = ω_k t + ε_k (2.80).

Rows of W: a (elevation), a_m (WF displacement, rolled-off amplitude), a_m ω, a_m ω², a k (slope).
Against e^{jθ}: ζ = Re Σ a z, displacement Im Σ a_m z, its derivatives Re Σ a_m ω z and −Im Σ a_m ω² z,
slope Im Σ a k z; |Σ a z|² is the squared envelope that drives the slowly varying drift (2.82).
"""
from __future__ import annotations

import numpy as np

from sim.kernels import njit


@njit
def wave_quantities(W, z):
    """q = [ζ, ξ, ξ̇, ξ̈, slope, |Σ a_k z_k|²] for phasors z (N,) and amplitude rows W (5, N)."""
    s = np.zeros(5, dtype=np.complex128)
    for i in range(5):
        acc = 0j
        for k in range(z.shape[0]):
            acc += W[i, k] * z[k]
        s[i] = acc
    q = np.empty(6)
    q[0] = s[0].real
    q[1] = s[1].imag
    q[2] = s[2].real
    q[3] = -s[3].imag
    q[4] = s[4].imag
    q[5] = s[0].real * s[0].real + s[0].imag * s[0].imag
    return q


@njit
def advance(W, z, rot):
    """z_k ← z_k e^{jω_k Δt} (one complex product per component instead of an exp), then the sums."""
    z *= rot
    return wave_quantities(W, z)


@njit
def evaluate(W, z, omega, phase, t):
    """z_k ← e^{j(ω_k t + ε_k)}, then the sums (the periodic re-evaluation that bounds rounding drift)."""
    for k in range(z.shape[0]):
        z[k] = np.exp(1j * (omega[k] * t + phase[k]))
    return wave_quantities(W, z)
