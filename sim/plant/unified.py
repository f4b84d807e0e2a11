"""Fossen's (2005) unified seaway model as a 6-DOF process plant.

Zero speed, eqs. (140)-(144):    η̇ = J(Θ)ν,  Mν̇ + Dν + μ + Gη = τ_env + τ,
                                 χ̇ = A_r χ + B_r ν,  μ = C_r χ,
    M = M_RB + A(∞), D = B(∞) + B_v(0) (B(∞) = 0, see sim/hydro/identify.py), G = C (hydrostatics).
Forward speed, eqs. (134)-(137): Mν̇ + C_RB ν + Dν + μ + g(η) = τ_env + τ,  χ̇ = A_r χ + B_r δν,
    δν = ν − ν̄, ν̄ = [U, 0, 0, 0, 0, 0] (42), D = Ñ(∞) + B_v(0) = B(∞) + U A(∞) L* + B_v(0) (112),
    C_RB = U M_RB L* (the U-linearised form under (103)); the memory fits Ñ(ω) − Ñ(∞) at that speed.
    O lies on the waterline, so r_w = 0 and J* = I (86).
`coriolis="nonlinear"` replaces C_RB by the skew-symmetric C_RB(ν) of M_RB (Fossen 2011) for large
angles and energy checks. The steady input τ̄ = C_RB ν̄ + D ν̄ holds u = U (Sec. 5.3): `tau_bar`.

State x = [η (6), ν (6), χ (n)]; all linear terms are one precomputed matrix F, so one RHS is one
(6+n)×(12+n) mat-vec plus the scalar kinematics. Fixed-step RK4, inputs held over a step, in one
compiled kernel (`_rk4`): in numpy the ~30 array operations of a step cost more than their arithmetic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numba import njit

from sim.hydro.data import HydroData
from sim.hydro.identify import from_arrays
from sim.plant.kinematics import THETA_MAX, coriolis


def l_star() -> np.ndarray:
    """L* (Fossen (2005) eq. (87)): L*(2,6) = 1, L*(3,5) = −1 (1-based)."""
    L = np.zeros((6, 6))
    L[1, 5], L[2, 4] = 1.0, -1.0
    return L


def viscous_low_frequency(d: HydroData) -> np.ndarray:
    """B_v at ω = 0 from the data's B_v(ω) (diagonal): constant entries kept, exponential ones
    (MSS: β e^{−αω}) extrapolated from the two lowest frequencies."""
    out = np.zeros((6, 6))
    w = d.freqs
    for i in range(6):
        b0, b1 = d.Bv[0, i, i], d.Bv[1, i, i]
        if b0 > 0 and b1 > 0 and not np.isclose(b0, b1):
            alpha = np.log(b0 / b1) / (w[1] - w[0])
            out[i, i] = b0 * np.exp(alpha * w[0])
        else:
            out[i, i] = b0
    return out


@dataclass
class PlantMatrices:
    U: float
    M: np.ndarray
    D: np.ndarray
    G: np.ndarray
    C_lin: np.ndarray      # U-linearised C_RB (zero at U = 0)
    M_RB: np.ndarray
    Ar: np.ndarray
    Br: np.ndarray
    Cr: np.ndarray
    nu_bar: np.ndarray


def _memory(d: HydroData, speed: int):
    return from_arrays(d.extra, speed)


def zero_speed_model(d: HydroData, viscous: bool = True) -> PlantMatrices:
    """(140)-(144): M = M_RB + A(∞), D = B(∞) + B_v(0), G, and the fluid memory at U = 0."""
    mem = _memory(d, d.speed_index(0.0))
    Ar, Br, Cr = mem.stacked()
    D = viscous_low_frequency(d) if viscous else np.zeros((6, 6))
    return PlantMatrices(0.0, d.MRB + mem.a_inf, D, d.C.copy(), np.zeros((6, 6)), d.MRB.copy(),
                         Ar, Br, Cr, np.zeros(6))


def forward_speed_model(d: HydroData, U: float, viscous: bool = True) -> PlantMatrices:
    """(134)-(137) with J* = I: M = M_RB + A(∞), D = B(∞) + U A(∞) L* + B_v(0), C_RB = U M_RB L*."""
    v = d.speed_index(U)
    mem = _memory(d, v)
    Ar, Br, Cr = mem.stacked()
    L = l_star()
    D = U * mem.a_inf @ L + (viscous_low_frequency(d) if viscous else 0.0)
    nu_bar = np.zeros(6)
    nu_bar[0] = U
    return PlantMatrices(float(U), d.MRB + mem.a_inf, D, d.C.copy(), U * d.MRB @ L, d.MRB.copy(),
                         Ar, Br, Cr, nu_bar)


def restrict(pm: PlantMatrices, dofs) -> tuple[PlantMatrices, np.ndarray]:
    """Keep only the DOFs in `dofs` (the others held at ν = 0): memory pairs outside are dropped and
    the inverse mass is that of the kept block. Returns the matrices and M⁻¹ (6×6, zero elsewhere)."""
    keep = np.zeros(6, dtype=bool)
    keep[list(dofs)] = True
    Minv = np.zeros((6, 6))
    idx = np.flatnonzero(keep)
    Minv[np.ix_(idx, idx)] = np.linalg.inv(pm.M[np.ix_(idx, idx)])
    rows = (np.abs(pm.Br[:, ~keep]).sum(axis=1) == 0) & (np.abs(pm.Cr[~keep, :]).sum(axis=0) == 0)
    return replace(pm, Ar=pm.Ar[np.ix_(rows, rows)], Br=pm.Br[rows], Cr=pm.Cr[:, rows]), Minv


class UnifiedPlant:
    """The 6-DOF plant: `step(tau, tau_env, dt)`, `eta`, `nu`, `chi`, `t`."""

    def __init__(self, pm: PlantMatrices, memory: bool = True, damping: bool = True,
                 coriolis_model: str = "linear", dofs=None):
        if coriolis_model not in ("linear", "nonlinear"):
            raise ValueError(f"coriolis_model: {coriolis_model!r} is not known (allowed: 'linear', 'nonlinear')")
        if not memory:
            pm = replace(pm, Ar=np.zeros((0, 0)), Br=np.zeros((0, 6)), Cr=np.zeros((6, 0)))
        if not damping:
            pm = replace(pm, D=np.zeros((6, 6)))
        if dofs is not None:
            pm, Minv = restrict(pm, dofs)
        else:
            Minv = np.linalg.inv(pm.M)
        self.pm, self.Minv = pm, Minv
        self.nonlinear = coriolis_model == "nonlinear"
        n = len(pm.Br)
        self.n_mem = n
        C = np.zeros((6, 6)) if self.nonlinear else pm.C_lin
        F = np.zeros((6 + n, 12 + n))
        F[:6, :6] = -Minv @ pm.G
        F[:6, 6:12] = -Minv @ (pm.D + C)
        F[:6, 12:] = -Minv @ pm.Cr
        F[6:, 6:12] = pm.Br
        F[6:, 12:] = pm.Ar
        self.F = F
        self.c0 = np.concatenate([np.zeros(6), -pm.Br @ pm.nu_bar])   # χ is driven by δν = ν − ν̄
        self.x = np.zeros(12 + n)
        self.x[6:12] = pm.nu_bar
        self.t = 0.0

    @classmethod
    def from_hydro(cls, src, U: float = 0.0, viscous: bool = True, **kw) -> UnifiedPlant:
        d = src if isinstance(src, HydroData) else HydroData.load(Path(src))
        pm = zero_speed_model(d, viscous) if U == 0.0 else forward_speed_model(d, U, viscous)
        return cls(pm, **kw)

    @property
    def eta(self) -> np.ndarray:
        return self.x[:6]

    @property
    def nu(self) -> np.ndarray:
        return self.x[6:12]

    @property
    def chi(self) -> np.ndarray:
        return self.x[12:]

    @property
    def mu(self) -> np.ndarray:
        return self.pm.Cr @ self.chi

    @property
    def tau_bar(self) -> np.ndarray:
        """Steady input for u = U (Fossen (2005) Sec. 5.3): C_RB ν̄ + D ν̄."""
        nb = self.pm.nu_bar
        C = coriolis(self.pm.M_RB, nb) if self.nonlinear else self.pm.C_lin
        return (C + self.pm.D) @ nb

    def rhs(self, x: np.ndarray, c: np.ndarray) -> np.ndarray:
        """ẋ for state x; c holds M⁻¹(τ + τ_env) in its first six rows and the constant χ drive."""
        xd = np.empty_like(x)
        if not _rhs(x, self.F, c, self.Minv, self.pm.M_RB, self.nonlinear, xd):
            _singular(x[4])
        return xd

    def step(self, tau, tau_env, dt: float, nu_c=None) -> None:
        """One RK4 step with τ and τ_env held (zero-order hold). A current ν_c (body axes, held) drives the
        fluid memory with the relative velocity ν − ν_c: a hull drifting with the water radiates no waves."""
        x = self.x.copy()
        tau = np.asarray(tau, dtype=float) + np.asarray(tau_env, dtype=float)
        c0 = self.c0 if nu_c is None else self.drive(nu_c)
        if not _rk4(x, tau, self.F, c0, self.Minv, self.pm.M_RB, self.nonlinear, dt):
            _singular(x[4])
        self.x = x
        self.t += dt

    def drive(self, nu_c) -> np.ndarray:
        """The constant part of ẋ for a current ν_c: χ driven by ν − ν̄ − ν_c."""
        c = self.c0.copy()
        c[6:] -= self.pm.Br @ np.asarray(nu_c, dtype=float)
        return c

    def energy(self) -> float:
        """½νᵀMν + ½ηᵀGη (Fossen (2005) eq. (139) plus the hydrostatic potential)."""
        nu, eta = self.nu, self.eta
        return 0.5 * float(nu @ self.pm.M @ nu) + 0.5 * float(eta @ self.pm.G @ eta)


def _singular(theta: float):
    raise ValueError(f"theta: {math.degrees(theta):.1f}° is at the Euler singularity (allowed range [-89, 89] deg)")


@njit(cache=True)
def _rhs(x, F, c, Minv, M_RB, nonlinear, out) -> bool:
    """out = ẋ: η̇ = J(Θ)ν (94) on scalars, [ν̇; χ̇] = F x + c, minus M⁻¹C_RB(ν)ν when nonlinear.
    False (out unset) at the Euler singularity |θ| > THETA_MAX, where T_Θ (93) does not exist."""
    phi, theta, psi = x[3], x[4], x[5]
    if abs(theta) > THETA_MAX:
        return False
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    u, v, w, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11]
    out[0] = cp * ct * u + (-sp * cf + cp * st * sf) * v + (sp * sf + cp * cf * st) * w
    out[1] = sp * ct * u + (cp * cf + sp * st * sf) * v + (-cp * sf + sp * cf * st) * w
    out[2] = -st * u + ct * sf * v + ct * cf * w
    out[3] = p + (sf * q + cf * r) * st / ct
    out[4] = cf * q - sf * r
    out[5] = (sf * q + cf * r) / ct
    out[6:] = F @ x + c
    if nonlinear:
        # C_RB(ν)ν = [ν₂ × a; ν₁ × a + ν₂ × b], a = M11ν₁ + M12ν₂, b = M21ν₁ + M22ν₂ (Fossen 2011, Thm 3.2)
        nu = x[6:12]
        m = M_RB @ nu
        cn = np.empty(6)
        cn[0] = q * m[2] - r * m[1]
        cn[1] = r * m[0] - p * m[2]
        cn[2] = p * m[1] - q * m[0]
        cn[3] = v * m[2] - w * m[1] + q * m[5] - r * m[4]
        cn[4] = w * m[0] - u * m[2] + r * m[3] - p * m[5]
        cn[5] = u * m[1] - v * m[0] + p * m[4] - q * m[3]
        out[6:12] -= Minv @ cn
    return True


@njit(cache=True)
def _rk4(x, tau, F, c0, Minv, M_RB, nonlinear, dt) -> bool:
    """x ← one classical RK4 step of ẋ = _rhs(x) in place, τ held; False at the Euler singularity."""
    c = c0.copy()
    c[:6] += Minv @ tau
    k1, k2, k3, k4 = np.empty_like(x), np.empty_like(x), np.empty_like(x), np.empty_like(x)
    if not _rhs(x, F, c, Minv, M_RB, nonlinear, k1):
        return False
    if not _rhs(x + 0.5 * dt * k1, F, c, Minv, M_RB, nonlinear, k2):
        return False
    if not _rhs(x + 0.5 * dt * k2, F, c, Minv, M_RB, nonlinear, k3):
        return False
    if not _rhs(x + dt * k3, F, c, Minv, M_RB, nonlinear, k4):
        return False
    x += (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    return True
