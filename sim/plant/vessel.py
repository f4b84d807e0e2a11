"""3-DOF horizontal-plane vessel model (2.63)-(2.68):

    η̇ = R(ψ) ν
    M ν̇ + C_RB(ν) ν + C_A(ν_r) ν_r + D_L ν_r + D_N(ν_r) ν_r = τ_thr + τ_env

ν_r = ν − ν_c is the velocity relative to the current (2.69)-(2.72). With the thesis' strict
form (current model "thesis") linear damping acts on ν and only D_N sees ν_r; the default
"linear" form lets D_L act on ν_r so a current drifts the vessel even with D_N = 0.
The arithmetic is written on scalars: for 3×3 it is several times faster than numpy.
"""
from __future__ import annotations

import math

import numpy as np

from sim.config import Vessel


def mass_matrix(v: Vessel) -> np.ndarray:
    """M = M_RB + M_A (2.66)."""
    rb, am = v.rigid_body, v.added_mass
    m = rb.mass
    return np.array([[m - am.x_udot, 0.0, 0.0],
                     [0.0, m - am.y_vdot, m * rb.xg - am.y_rdot],
                     [0.0, m * rb.xg - am.n_vdot, rb.iz - am.n_rdot]])


def linear_damping(v: Vessel) -> np.ndarray:
    """D_L (2.68)."""
    d = v.damping
    return np.array([[-d.x_u, 0.0, 0.0], [0.0, -d.y_v, -d.y_r], [0.0, -d.n_v, -d.n_r]])


def vessel_matrices(v: Vessel) -> tuple[np.ndarray, np.ndarray]:
    """(M, D_L): the linear model the observer and the controller are designed on."""
    return mass_matrix(v), linear_damping(v)


class VesselModel:
    """Right-hand side of the 3-DOF model for a fixed vessel and model options."""

    def __init__(self, vessel: Vessel, coriolis: bool = True, nonlinear_damping: bool = False,
                 current_model: str = "linear"):
        self.vessel = vessel
        self.M = mass_matrix(vessel)
        self.Minv = np.linalg.inv(self.M)
        self.D = linear_damping(vessel)
        self.coriolis = coriolis
        self.nonlinear = nonlinear_damping
        self.current_relative_linear = current_model == "linear"
        rb, am, d = vessel.rigid_body, vessel.added_mass, vessel.damping
        self._m, self._xg = rb.mass, rb.xg
        self._xud, self._yvd, self._yrd = am.x_udot, am.y_vdot, am.y_rdot
        self._dn = (-d.x_uu, -d.y_vv, -d.n_rr)
        self._Mi = self.Minv.tolist()
        self._D = self.D.tolist()

    def nu_dot(self, psi: float, u: float, v: float, r: float, tau, vc_n) -> tuple[float, float, float]:
        """ν̇ for body velocity (u, v, r), total external force tau (3) and Earth-fixed current vc_n (2)."""
        c, s = math.cos(psi), math.sin(psi)
        uc = c * vc_n[0] + s * vc_n[1]          # ν_c = Rᵀ(ψ) v_c (2.70)
        vcb = -s * vc_n[0] + c * vc_n[1]
        ur, vr = u - uc, v - vcb
        # Velocity seen by D_L and the added-mass Coriolis: relative (default) or absolute (strict (2.72)).
        ua, va = (ur, vr) if self.current_relative_linear else (u, v)
        (d11, _, _), (_, d22, d23), (_, d32, d33) = self._D
        f1 = -d11 * ua
        f2 = -d22 * va - d23 * r
        f3 = -d32 * va - d33 * r
        if self.nonlinear:
            f1 -= self._dn[0] * abs(ur) * ur
            f2 -= self._dn[1] * abs(vr) * vr
            f3 -= self._dn[2] * abs(r) * r
        if self.coriolis:
            c1, c2, c3 = self.coriolis_force(u, v, r, ua, va)
            f1 += c1
            f2 += c2
            f3 += c3
        f1 += tau[0]
        f2 += tau[1]
        f3 += tau[2]
        mi = self._Mi
        return (mi[0][0] * f1 + mi[0][1] * f2 + mi[0][2] * f3,
                mi[1][0] * f1 + mi[1][1] * f2 + mi[1][2] * f3,
                mi[2][0] * f1 + mi[2][1] * f2 + mi[2][2] * f3)

    def coriolis_force(self, u: float, v: float, r: float, ua: float, va: float) -> tuple[float, float, float]:
        """−C_RB(ν)ν − C_A(ν_a)ν_a (2.63): rigid body on ν, added mass (Munk) on ν_a = ν_r or ν."""
        m, xg = self._m, self._xg
        # C_RB(ν)ν with x_G (Fossen 2011, 3-DOF); skew, so it does no work.
        a = m * (xg * r + v)
        b = self._yvd * va + self._yrd * r
        return (a * r - b * r,
                -m * u * r + self._xud * ua * r,
                -(a * u - m * u * v) - (-b * ua + self._xud * ua * va))

    def rhs(self, x, tau, vc_n) -> tuple:
        """ẋ for x = (x, y, ψ, u, v, r)."""
        psi, u, v, r = x[2], x[3], x[4], x[5]
        c, s = math.cos(psi), math.sin(psi)
        a = self.nu_dot(psi, u, v, r, tau, vc_n)
        return (c * u - s * v, s * u + c * v, r, a[0], a[1], a[2])

    def step(self, x, tau, vc_n, h: float) -> tuple[tuple, tuple]:
        """One RK4 step with τ and current held (zero-order hold). Returns (x_next, ν̇ at the start)."""
        f = self.rhs
        x0, x1, x2, x3, x4, x5 = x
        a0, a1, a2, a3, a4, a5 = f(x, tau, vc_n)
        q = 0.5 * h
        b0, b1, b2, b3, b4, b5 = f((x0 + q * a0, x1 + q * a1, x2 + q * a2,
                                    x3 + q * a3, x4 + q * a4, x5 + q * a5), tau, vc_n)
        c0, c1, c2, c3, c4, c5 = f((x0 + q * b0, x1 + q * b1, x2 + q * b2,
                                    x3 + q * b3, x4 + q * b4, x5 + q * b5), tau, vc_n)
        d0, d1, d2, d3, d4, d5 = f((x0 + h * c0, x1 + h * c1, x2 + h * c2,
                                    x3 + h * c3, x4 + h * c4, x5 + h * c5), tau, vc_n)
        k = h / 6.0
        xn = (x0 + k * (a0 + 2.0 * (b0 + c0) + d0), x1 + k * (a1 + 2.0 * (b1 + c1) + d1),
              x2 + k * (a2 + 2.0 * (b2 + c2) + d2), x3 + k * (a3 + 2.0 * (b3 + c3) + d3),
              x4 + k * (a4 + 2.0 * (b4 + c4) + d4), x5 + k * (a5 + 2.0 * (b5 + c5) + d5))
        return xn, (a3, a4, a5)

    def kinetic_energy(self, nu) -> float:
        nu = np.asarray(nu, dtype=float)
        return 0.5 * float(nu @ self.M @ nu)
