"""DP controller: PID in the reference-parallel frame with feedforward, anti-windup and acceleration
feedback (Lindegaard 2003, Ch. 5-6; docs/theory/controller.md §3-§5).

Output feedback law (5.68)-(5.72), certainty equivalence on the observer's η̂, ν̂, ν̇̂:
    η̂_e = η̂ − η_d,   ν̂_e = ν̂ − Rᵀ(ψ̂_e)ν_d
    τ̂ = −K_i Rᵀ(ψ̂)ξ − K_p Rᵀ(ψ̂)η̂_e − K_d ν̂_e − K_a a_f + τ̂_rff
    ξ̇ = η̂_e − (1/T_aw) R K_i⁻¹ (τ_sat − τ̂)          (anti-windup by back-calculation, §6)
    a_f ← α a_f + (1 − α) Π ν̇̂_e,   α = e^{−h/T_f}     (first-order AFB filter (5.52), exact update)
Gains by pole placement with the virtual mass M_a = M + K_aΠ (5.55)-(5.64), or given directly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sim.analysis.loops import PI_SURGE_SWAY, validate_gains
from sim.config import F
from sim.frames import S, rot, to_body, to_earth, wrap  # noqa: F401 (re-exported for callers)


class ControllerGains(BaseModel):
    """Operator-tunable controller parameters (docs/theory/controller.md §6): unit, default, allowed range."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    synthesis: Literal["poles", "direct"] = Field(
        "poles", description="'poles': K from Ω, Λ, K_i, γ (5.55)-(5.64); 'direct': K_p, K_d, K_i given")
    omega_x: float = F(1.2, 0.05, 3.0, "rad/s", "closed-loop natural frequency Ω, surge (6.1)")
    omega_y: float = F(0.7, 0.05, 3.0, "rad/s", "closed-loop natural frequency Ω, sway (6.1)")
    omega_psi: float = F(0.8, 0.05, 3.0, "rad/s", "closed-loop natural frequency Ω, yaw (6.1)")
    zeta_x: float = F(1.0, 0.3, 2.0, "-", "relative damping Λ, surge (6.2)")
    zeta_y: float = F(1.0, 0.3, 2.0, "-", "relative damping Λ, sway (6.2)")
    zeta_psi: float = F(1.0, 0.3, 2.0, "-", "relative damping Λ, yaw (6.2)")
    ki_mode: Literal["fixed_ki", "fixed_kibar"] = Field(
        "fixed_ki", description="'fixed_ki': K_i as given (Ch. 6); 'fixed_kibar': K_i = M_a K̄_i (5.64)")
    ki_x: float = F(0.02, 0.0, 1e9, "N/(m s)", "integral gain K_i, surge (6.3); also used by 'direct'")
    ki_y: float = F(0.02, 0.0, 1e9, "N/(m s)", "integral gain K_i, sway (6.3)")
    ki_psi: float = F(0.02, 0.0, 1e9, "N m/(rad s)", "integral gain K_i, yaw (6.3)")
    kibar_x: float = F(0.0, 0.0, 5.0, "1/s^3", "normalised integral gain K̄_i, surge (5.64)")
    kibar_y: float = F(0.0, 0.0, 5.0, "1/s^3", "normalised integral gain K̄_i, sway (5.64)")
    kibar_psi: float = F(0.0, 0.0, 5.0, "1/s^3", "normalised integral gain K̄_i, yaw (5.64)")
    kp_x: float = F(0.5, 0.0, 1e12, "N/m", "'direct' K_p, surge (7.53)")
    kp_y: float = F(0.8, 0.0, 1e12, "N/m", "'direct' K_p, sway (7.53)")
    kp_psi: float = F(0.5, 0.0, 1e12, "N m/rad", "'direct' K_p, yaw (7.53)")
    kd_x: float = F(8.0, 0.0, 1e12, "N s/m", "'direct' K_d, surge (7.54)")
    kd_y: float = F(6.0, 0.0, 1e12, "N s/m", "'direct' K_d, sway (7.54)")
    kd_psi: float = F(1.0, 0.0, 1e12, "N m s/rad", "'direct' K_d, yaw (7.54)")
    gamma_x: float = F(0.0, 0.0, 3.0, "-", "acceleration feedback γ1: K_a11 = γ1 m11 (Table 6.1)")
    gamma_y: float = F(0.0, 0.0, 3.0, "-", "acceleration feedback γ2: K_a22 = γ2 m22")
    t_f: float = F(0.5, 0.05, 5.0, "s", "AFB low-pass time constant T_f (5.52)")
    t_aw: float = F(10.0, 0.1, 1000.0, "s", "anti-windup back-calculation time T_aw")
    integral_limit: float = F(0.5, 0.0, 1.0, "-", "integral force limit per DOF, fraction of thrust capacity")
    wind_feedforward: bool = Field(True, description="cancel the measured wind's load (anemometer, Sec. 2.6)")


PRESETS: dict[str, dict] = {
    # Ch. 6 experiment gains (6.1)-(6.4): common Ω, Λ, K_i = 0.02 I fixed; AFB in surge only.
    "pid": dict(synthesis="poles", omega_x=1.2, omega_y=0.7, omega_psi=0.8, zeta_x=1.0, zeta_y=1.0,
                zeta_psi=1.0, ki_mode="fixed_ki", ki_x=0.02, ki_y=0.02, ki_psi=0.02, gamma_x=0.0, gamma_y=0.0,
                t_f=0.5),
    "low": {},
    "high": {},
    # Ch. 7 allocation experiment (7.53)-(7.54): small gains, no integral action.
    "ch7": dict(synthesis="direct", kp_x=0.5, kp_y=0.8, kp_psi=0.5, kd_x=8.0, kd_y=6.0, kd_psi=1.0,
                ki_x=0.0, ki_y=0.0, ki_psi=0.0, gamma_x=0.0, gamma_y=0.0),
    # Console default [A]: softer than Ch. 6 and with an integrator that settles in tens of seconds
    # (K̄_i = 0.1 Ω³: integrator pole ≈ −0.1 Ω, Routh bound 2ζΩ³).
    "default": dict(synthesis="poles", omega_x=0.8, omega_y=0.6, omega_psi=0.8, zeta_x=1.0, zeta_y=1.0,
                    zeta_psi=1.0, ki_mode="fixed_kibar", kibar_x=0.0512, kibar_y=0.0216, kibar_psi=0.0512,
                    gamma_x=0.0, gamma_y=0.0, t_f=0.5),
}
PRESETS["low"] = {**PRESETS["pid"], "gamma_x": 0.78}
PRESETS["high"] = {**PRESETS["pid"], "gamma_x": 2.0}


def preset(name: str) -> ControllerGains:
    if name not in PRESETS:
        raise ValueError(f"controller_preset: unknown preset '{name}' (allowed: {', '.join(PRESETS)})")
    return ControllerGains(**PRESETS[name])


@dataclass(frozen=True)
class GainMatrices:
    Kp: np.ndarray
    Kd: np.ndarray
    Ki: np.ndarray
    Ka: np.ndarray       # (3, 2) acceleration feedback on Π ν̇ (5.44)
    Ma: np.ndarray       # virtual mass M + K_a Π (5.46)
    t_f: float


def synthesise(g: ControllerGains, M: np.ndarray, D: np.ndarray) -> GainMatrices:
    """(5.55)-(5.64): K_p = M_a Ω², K_d = 2 M_a Λ Ω − D_L, K_i = M_a K̄_i (or fixed), K_a = diag(γ m)."""
    Ka = np.zeros((3, 2))
    Ka[0, 0] = g.gamma_x * M[0, 0]
    Ka[1, 1] = g.gamma_y * M[1, 1]
    Ma = M + Ka @ PI_SURGE_SWAY
    if g.synthesis == "direct":
        Kp = np.diag([g.kp_x, g.kp_y, g.kp_psi])
        Kd = np.diag([g.kd_x, g.kd_y, g.kd_psi])
        Ki = np.diag([g.ki_x, g.ki_y, g.ki_psi])
    else:
        W = np.diag([g.omega_x, g.omega_y, g.omega_psi])
        L = np.diag([g.zeta_x, g.zeta_y, g.zeta_psi])
        Kp = Ma @ W @ W
        Kd = 2.0 * Ma @ L @ W - D
        if g.ki_mode == "fixed_ki":
            Ki = np.diag([g.ki_x, g.ki_y, g.ki_psi])
        else:
            Ki = Ma @ np.diag([g.kibar_x, g.kibar_y, g.kibar_psi])
    return GainMatrices(Kp, Kd, Ki, Ka, Ma, g.t_f)


# ------------------------------------------------------------------ the controller

@dataclass
class ControllerState:
    xi: np.ndarray = field(default_factory=lambda: np.zeros(3))     # ξ, Earth frame [m s, m s, rad s]
    af: np.ndarray = field(default_factory=lambda: np.zeros(2))     # AFB filter state [m/s²]


class Controller:
    """The DP control law, stepped once per control period: `compute` then `advance`."""

    def __init__(self, M: np.ndarray, D: np.ndarray, gains: ControllerGains | None = None,
                 capacity: np.ndarray | None = None, h: float = 0.04):
        self.M, self.D = np.asarray(M, float), np.asarray(D, float)
        self.capacity = np.full(3, np.inf) if capacity is None else np.asarray(capacity, float)
        self.h = h
        self.state = ControllerState()
        self.gains = gains or preset("default")
        self.K = synthesise(self.gains, self.M, self.D)
        self.report = validate_gains(self.K, self.M, self.D, h)
        self._last: dict = {}
        self._floats_for, self._floats_of = None, None   # float copies of K (see _floats)

    # -------------------------------------------------------------- gains
    def set_gains(self, values: dict, psi: float = 0.0) -> ControllerGains:
        """Validate (pydantic ranges, then §6 order) and apply; the integral force does not jump."""
        g = ControllerGains.model_validate({**self.gains.model_dump(), **values})
        K = synthesise(g, self.M, self.D)
        report = validate_gains(K, self.M, self.D, self.h)
        # bumpless K_i change (§6): keep −K_i Rᵀ ξ
        f_i = self.integral_force(psi)
        self.gains, self.K, self.report = g, K, report
        self.set_integral_force(f_i, psi)
        return g

    def set_rate(self, h: float) -> None:
        if abs(h - self.h) > 1e-12:
            self.report = validate_gains(self.K, self.M, self.D, h)
            self.h = h

    # -------------------------------------------------------------- integrator helpers
    def integral_force(self, psi: float) -> np.ndarray:
        return -self.K.Ki @ rot(psi).T @ self.state.xi

    def set_integral_force(self, f: np.ndarray, psi: float, dofs=(True, True, True)) -> np.ndarray:
        """Set ξ so that −K_i Rᵀ ξ = f where K_i allows it (clamped); returns the force left over."""
        lim = self.gains.integral_limit * self.capacity
        f = np.clip(np.asarray(f, float), -lim, lim)
        R = rot(psi)
        xb = R.T @ self.state.xi
        Ki = self.K.Ki
        ki = np.diag(Ki)
        free = [j for j in range(3) if dofs[j] and ki[j] > 0]
        if free and np.count_nonzero(Ki - np.diag(ki)):
            # A coupled K_i (a hull with sway-yaw coupling in M or D): solve the free DOFs of ξ so that their
            # forces are exactly f, the others held. Inverting the diagonal alone would leave a clamped force
            # beyond its limit, and the next clamp would pin ξ there, so a wound-up integral never unwound.
            fixed = [j for j in range(3) if j not in free]
            rhs = -f[free] - Ki[np.ix_(free, fixed)] @ xb[fixed]
            try:
                xb[free] = np.linalg.solve(Ki[np.ix_(free, free)], rhs)
            except np.linalg.LinAlgError:
                xb[free] = rhs / ki[free]
        else:
            for j in free:
                xb[j] = -f[j] / ki[j]
        self.state.xi = R @ xb
        return np.asarray(f) - self.integral_force(psi)

    # -------------------------------------------------------------- stepping
    # compute and advance run every control period on 3-vectors, where numpy costs ~1 µs per call:
    # they work on plain floats (gain matrices as nested lists, cached per synthesised gain set).
    def _floats(self) -> dict:
        K = self.K
        if self._floats_for is not K:
            ki = np.diag(K.Ki).tolist()
            self._floats_of = dict(Kp=K.Kp.tolist(), Kd=K.Kd.tolist(), Ki=K.Ki.tolist(), Ka=K.Ka.tolist(),
                            M=self.M.tolist(), D=self.D.tolist(), ki=ki,
                            ki_inv=[1.0 / k if k > 0 else 0.0 for k in ki])
            self._floats_for = K
        return self._floats_of

    def compute(self, eta_hat, nu_hat, nu_dot_hat, eta_d, nu_d, nu_dot_d) -> np.ndarray:
        """τ̂ of (5.71) for the current estimate and reference (all 3 DOF, body frame)."""
        F = self._floats()
        eta_hat, nu_hat = _fl(eta_hat), _fl(nu_hat)
        d = _fl(eta_d)
        ex, ey, epsi = eta_hat[0] - d[0], eta_hat[1] - d[1], eta_hat[2] - d[2]
        psi = eta_hat[2]
        epsi = wrap(epsi)
        # R_eᵀ ν_d, R_eᵀ ν̇_d, Rᵀ η_e, Rᵀ ξ
        ce, se = math.cos(epsi), math.sin(epsi)
        vx, vy, vr = _fl(nu_d)
        ax, ay, ar = _fl(nu_dot_d)
        rv = (ce * vx + se * vy, -se * vx + ce * vy, vr)
        nu_e = [n - v for n, v in zip(nu_hat, rv)]
        # r_e Sᵀ R_eᵀ ν_d + R_eᵀ ν̇_d, with Sᵀ x = [x₂, −x₁, 0]
        r_e = nu_hat[2] - vr
        ff_acc = (r_e * rv[1] + ce * ax + se * ay, -r_e * rv[0] - se * ax + ce * ay, ar)
        tau_rff = _add(_mv(F["D"], rv), _mv(F["M"], ff_acc))
        c, s = math.cos(psi), math.sin(psi)
        f_i = [-v for v in _mv(F["Ki"], _body(c, s, self.state.xi.tolist()))]
        kp_e = _mv(F["Kp"], _body(c, s, (ex, ey, epsi)))
        kd_e = _mv(F["Kd"], nu_e)
        ka_a = _mv2(F["Ka"], self.state.af.tolist())
        tau = [f_i[i] - kp_e[i] - kd_e[i] - ka_a[i] + tau_rff[i] for i in range(3)]
        nd = _fl(nu_dot_hat)
        self._last = dict(psi=psi, cs=(c, s), eta_e=(ex, ey, epsi), tau=tau,
                          nu_dot_e=(nd[0] - ff_acc[0], nd[1] - ff_acc[1], nd[2] - ff_acc[2]))
        return np.array(tau)

    def advance(self, tau_sat: np.ndarray | None = None, dofs=(True, True, True), afb: bool = True) -> None:
        """Integrator (with back-calculation) and AFB filter after the allocation reported τ_sat."""
        if not self._last:
            return
        h, K, st = self.h, self.K, self.state
        L = self._last
        F = self._floats()
        c, s = L["cs"]                  # cos ψ̂, sin ψ̂ of compute
        ki, ki_inv = F["ki"], F["ki_inv"]
        xi_dot = L["eta_e"]
        if tau_sat is not None:
            k = 1.0 / self.gains.t_aw
            ts = _fl(tau_sat)
            t = L["tau"]
            e = _earth(c, s, (ki_inv[0] * (ts[0] - t[0]), ki_inv[1] * (ts[1] - t[1]), ki_inv[2] * (ts[2] - t[2])))
            xi_dot = (xi_dot[0] - k * e[0], xi_dot[1] - k * e[1], xi_dot[2] - k * e[2])
        # freeze ξ where K_i = 0 (body axes) and for DOFs out of control
        xb_dot = [v if (dofs[i] and ki[i] > 0) else 0.0 for i, v in enumerate(_body(c, s, xi_dot))]
        step = _earth(c, s, xb_dot)
        x0, x1, x2 = st.xi.tolist()
        xi = [x0 + h * step[0], x1 + h * step[1], x2 + h * step[2]]
        st.xi = np.array(xi)
        # clamp the integral force −K_i Rᵀ ξ to its share of the thrust capacity
        f_i = [-v for v in _mv(F["Ki"], _body(c, s, xi))]
        il = self.gains.integral_limit
        lim = [il * cap for cap in self.capacity.tolist()]
        if abs(f_i[0]) > lim[0] or abs(f_i[1]) > lim[1] or abs(f_i[2]) > lim[2]:
            self.set_integral_force(np.clip(f_i, [-m for m in lim], lim), L["psi"])
        if afb and dofs[0] and dofs[1]:
            a = math.exp(-h / K.t_f)
            af = st.af.tolist()
            st.af = np.array([a * af[0] + (1.0 - a) * L["nu_dot_e"][0], a * af[1] + (1.0 - a) * L["nu_dot_e"][1]])

    def reset_filter(self, nu_dot_e: np.ndarray) -> None:
        self.state.af = PI_SURGE_SWAY @ np.asarray(nu_dot_e, float)

    def snapshot(self) -> dict:
        K = self.K
        return {"Kp": K.Kp.tolist(), "Kd": K.Kd.tolist(), "Ki": K.Ki.tolist(), "Ka": K.Ka.tolist(),
                "xi": self.state.xi.tolist(), "af": self.state.af.tolist(), "validation": self.report}


# ------------------------------------------------------------------ float helpers (hot path)

def _fl(v) -> list:
    """A 3-vector (array or sequence) as a list of floats; a list is taken as it is (ReferenceModel.outputs_floats
    gives lists of floats; compute and advance only read their inputs)."""
    if type(v) is list:
        return v
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def _mv(A: list, v) -> list:
    """A v for a 3×3 nested-list matrix."""
    return [r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in A]


def _mv2(A: list, v) -> list:
    """A v for a 3×2 nested-list matrix (K_a)."""
    return [r[0] * v[0] + r[1] * v[1] for r in A]


def _add(a, b) -> list:
    return [x + y for x, y in zip(a, b)]


def _body(c: float, s: float, v) -> tuple:
    """Rᵀ(ψ) v, c = cos ψ, s = sin ψ."""
    return (c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2])


def _earth(c: float, s: float, v) -> tuple:
    """R(ψ) v."""
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])
