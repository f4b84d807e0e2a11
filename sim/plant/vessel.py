"""3-DOF horizontal-plane vessel model (2.63)-(2.68):

    η̇ = R(ψ) ν
    M ν̇ + C_RB(ν) ν + C_A(ν_r) ν_r + D_L ν_r + D_N(ν_r) ν_r = τ_thr + τ_env

ν_r = ν − ν_c is the velocity relative to the current (2.69)-(2.72). With the thesis' strict
form (current model "thesis") linear damping acts on ν and only D_N sees ν_r; the default
"linear" form lets D_L act on ν_r so a current drifts the vessel even with D_N = 0.
The arithmetic is the compiled kernel sim/kernels/vessel.py.
"""
from __future__ import annotations

import numpy as np

from sim.config import Vessel
from sim.kernels import vessel as kv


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
    """Right-hand side of the 3-DOF model for a fixed vessel and model options; the arithmetic is
    the compiled kernel sim/kernels/vessel.py."""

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
        # kernel parameters: [m, x_G, X_u̇, Y_v̇, Y_ṙ, −X_|u|u, −Y_|v|v, −N_|r|r] and the model options
        self.p = np.array([rb.mass, rb.xg, am.x_udot, am.y_vdot, am.y_rdot, -d.x_uu, -d.y_vv, -d.n_rr])
        self.flags = np.array([coriolis, nonlinear_damping, self.current_relative_linear])

    def nu_dot(self, psi: float, u: float, v: float, r: float, tau, vc_n) -> np.ndarray:
        """ν̇ for body velocity (u, v, r), total external force tau (3) and Earth-fixed current vc_n (2)."""
        x = np.array([0.0, 0.0, psi, u, v, r])
        return kv.nu_dot(x, _vec(tau), _vec(vc_n), self.Minv, self.D, self.p, self.flags)

    def coriolis_force(self, u: float, v: float, r: float, ua: float, va: float) -> np.ndarray:
        """−C_RB(ν)ν − C_A(ν_a)ν_a (2.63): rigid body on ν, added mass (Munk) on ν_a = ν_r or ν."""
        return kv.coriolis_force(np.array([u, v, r]), np.array([ua, va, r]), self.p)

    def rhs(self, x, tau, vc_n) -> np.ndarray:
        """ẋ for x = (x, y, ψ, u, v, r)."""
        return kv.rhs(_vec(x), _vec(tau), _vec(vc_n), self.Minv, self.D, self.p, self.flags)

    def step(self, x, tau, vc_n, h: float) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step with τ and current held (zero-order hold). Returns (x_next, ν̇ at the start)."""
        xn, nd0, _ = self.advance(_vec(x), _vec(tau), _vec(vc_n), h)
        return xn, nd0

    def advance(self, x: np.ndarray, tau: np.ndarray, vc_n: np.ndarray, h: float):
        """RK4 step on float arrays: (x_next, ν̇ at the start, ν̇ at x_next)."""
        return kv.rk4(x, tau, vc_n, h, self.Minv, self.D, self.p, self.flags)

    def kinetic_energy(self, nu) -> float:
        nu = np.asarray(nu, dtype=float)
        return 0.5 * float(nu @ self.M @ nu)


def _vec(v) -> np.ndarray:
    return np.asarray(v, dtype=np.float64)
