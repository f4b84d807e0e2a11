"""6-DOF kinematics: R_bⁿ(Θ) (Fossen (2005) eqs. (90), (91) corrected), T_Θ (93), J(Θ) (94), the
small-angle R_bʰ (58) and the skew-symmetric rigid-body Coriolis matrix from a mass matrix.

The printed (91) swaps φ and θ in four entries and is not orthogonal; this is the product
R_z,ψ R_y,θ R_x,φ of the principal rotations (18)-(20), which is.
"""
from __future__ import annotations

import math

import numpy as np

THETA_MAX = math.radians(89.0)   # T_Θ (93) is singular at θ = ±90°


def skew(a) -> np.ndarray:
    """S(a) with a × b = S(a) b (Fossen (2005) eq. (16))."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_bⁿ = R_z,ψ R_y,θ R_x,φ (Fossen (2005) eqs. (90), (91) corrected)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sp * st * sf, -cp * sf + sp * cf * st],
        [-st, ct * sf, ct * cf]])


def t_theta(phi: float, theta: float) -> np.ndarray:
    """T_Θ (Fossen (2005) eq. (93)); raises near θ = ±90° where the Euler angles are singular."""
    if abs(theta) > THETA_MAX:
        raise ValueError(f"theta: {math.degrees(theta):.1f}° is at the Euler singularity (allowed range [-89, 89] deg)")
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def jacobian(eta) -> np.ndarray:
    """J(Θ) = diag(R_bⁿ, T_Θ) (Fossen (2005) eqs. (94), (95)): η̇ = J(Θ) ν."""
    J = np.zeros((6, 6))
    J[:3, :3] = rotation(eta[3], eta[4], eta[5])
    J[3:, 3:] = t_theta(eta[3], eta[4])
    return J


def rotation_small(xi4: float, xi5: float, xi6: float) -> np.ndarray:
    """R_bʰ to first order in the perturbation angles (Fossen (2005) eq. (58))."""
    return np.array([[1.0, -xi6, xi5], [xi6, 1.0, -xi4], [-xi5, xi4, 1.0]])


def coriolis(M: np.ndarray, nu) -> np.ndarray:
    """Skew-symmetric C(ν) of a symmetric 6×6 mass matrix (Fossen 2011, Thm 3.2):
    C = [[0, −S(M11ν1 + M12ν2)], [−S(M11ν1 + M12ν2), −S(M21ν1 + M22ν2)]], so νᵀC(ν)ν = 0."""
    nu = np.asarray(nu, dtype=float)
    a = M[:3, :3] @ nu[:3] + M[:3, 3:] @ nu[3:]
    b = M[3:, :3] @ nu[:3] + M[3:, 3:] @ nu[3:]
    C = np.zeros((6, 6))
    Sa = skew(a)
    C[:3, 3:] = -Sa
    C[3:, :3] = -Sa
    C[3:, 3:] = -skew(b)
    return C
