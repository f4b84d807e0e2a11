"""Irregular long-crested waves: a seeded sum of JONSWAP components.

- Elevation ζ(t) = Σ a_k cos(θ_k), θ_k = ω_k t + ε_k, at the Earth-frame origin (2.80). Evaluating
  at a fixed point keeps twin sessions comparable and costs one sin/cos pair per component.
- First-order (WF) motion is superposed on the LF states (3.37-3.38, 4.25-4.27): along the
  propagation direction a body displacement a_k·RAO·sin θ_k, so WF velocity and acceleration are
  its exact time derivatives. Surge/sway/yaw RAO gains are [A] (the thesis models WF motion, not
  forces, and gives no RAO); they hold at ω_p and roll off as 2/(1+(ω/ω_p)^n), since waves much
  shorter than the hull move it little.
- A sea-state ramp (Simulation.set_environment with ramp_s) draws the target sea's components once and
  cross-fades the two sums, weights (1 − f)k and f k with k chosen so that 4·std(ζ) is the interpolated
  Hs at every f (the two draws are independent): no step in the elevation, no redraw per step.
- Slowly varying drift (2.82) summed over all pairs (docs/theory/errata.md), f = H_W |Σ a_k e^{jθ_k}|²
  with a constant H_W [A]: mean H_W Σ a_k², difference-frequency content only.
"""
from __future__ import annotations

import math

import numpy as np

from sim.config import Waves as WavesConfig


def jonswap(omega: np.ndarray, hs: float, tp: float, gamma: float) -> np.ndarray:
    """JONSWAP S(ω) [m² s] scaled so that m0 = Hs²/16 over all ω (DNV form, A_γ = 1 − 0.287 ln γ)."""
    wp = 2.0 * math.pi / tp
    omega = np.asarray(omega, dtype=float)
    sigma = np.where(omega <= wp, 0.07, 0.09)
    peak = gamma ** np.exp(-((omega - wp) ** 2) / (2.0 * sigma ** 2 * wp ** 2))
    a_gamma = 1.0 - 0.287 * math.log(gamma)
    return a_gamma * (5.0 / 16.0) * hs ** 2 * wp ** 4 * omega ** -5.0 * np.exp(-1.25 * (wp / omega) ** 4) * peak


def components(cfg: WavesConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies (jittered inside equal bins, so the record does not repeat), amplitudes and phases.

    Amplitudes a_k = √(2 S(ω_k) Δω), rescaled so Σ a_k²/2 = Hs²/16 exactly: 4·std(ζ) → Hs.
    """
    n = cfg.n_components
    wp = 2.0 * math.pi / cfg.tp
    lo, hi = cfg.omega_min_factor * wp, cfg.omega_max_factor * wp
    dw = (hi - lo) / n
    omega = lo + dw * (np.arange(n) + rng.uniform(0.0, 1.0, n))
    phase = rng.uniform(0.0, 2.0 * math.pi, n)
    amp = np.sqrt(2.0 * jonswap(omega, max(cfg.hs, 1e-12), cfg.tp, cfg.gamma) * dw)
    total = float(np.sum(amp ** 2))
    amp = amp * (math.sqrt(cfg.hs ** 2 / 8.0 / total) if cfg.hs > 0 and total > 0 else 0.0)
    return omega, amp, phase


def blend_weights(f: float, h0: float, h1: float, hs: float) -> tuple[float, float]:
    """Weights (1 − f)k and f k of two independent seas of H_s h0 and h1 so that 4·std(ζ) = hs."""
    den = math.sqrt(((1.0 - f) * h0) ** 2 + (f * h1) ** 2)
    k = hs / den if den > 0.0 else 0.0
    return (1.0 - f) * k, f * k


class Waves:
    """Wave state at time t: elevation, WF motion (body axes) and drift force (Earth axes)."""

    def __init__(self, cfg: WavesConfig, rng: np.random.Generator):
        self.rng = rng
        self._next: Waves | None = None     # the target sea of a ramp under way
        self._alpha, self._beta = 1.0, 0.0
        self.configure(cfg)

    def configure(self, cfg: WavesConfig) -> None:
        self.cfg = cfg
        # The draws happen on every (re)configuration, in a fixed order: deterministic per seed and command log.
        self.omega, self.amp, self.phase = components(cfg, self.rng)
        self.direction = math.radians(cfg.direction_deg)
        g = 9.81
        k = self.omega ** 2 / g  # deep-water wave number
        w = self.omega
        wp = 2.0 * math.pi / cfg.tp
        n = cfg.rao_rolloff
        shape = 2.0 / (1.0 + (w / wp) ** n) if n > 0 else np.ones_like(w)
        # Motion rows use the rolled-off amplitudes; elevation and slope the wave itself.
        a_m = self.amp * shape
        a = self.amp
        # One real (5 × N) by complex (N) product per step gives every wave quantity.
        self._w = np.vstack([a, a_m, a_m * w, a_m * w ** 2, a * k]).astype(complex)  # complex: no cast per step
        self.active = cfg.hs > 0.0
        self._z = np.ones(len(self.omega), dtype=complex)
        self._dt, self._rot = None, None
        self.zero()

    def zero(self) -> None:
        self.elevation = 0.0
        self.disp = self.vel = self.acc = self.slope = 0.0
        self.drift = 0.0

    def update(self, t: float) -> None:
        """Evaluate all components at time t: z_k = e^{jθ_k}."""
        nxt = self._next
        if nxt is not None:
            nxt._z = np.exp(1j * (nxt.omega * t + nxt.phase))
        if self.active or nxt is not None:
            self._set(np.exp(1j * (self.omega * t + self.phase)))

    # ------------------------------------------------------------------ a sea-state ramp
    def start_blend(self, cfg: WavesConfig, t: float) -> None:
        """Begin a ramp to `cfg` at time t: its components are drawn now (the same stream, one draw, as a
        configure); until blend() is called the sea is this one alone."""
        nxt = Waves.__new__(Waves)
        nxt.rng, nxt._next, nxt._alpha, nxt._beta = self.rng, None, 1.0, 0.0
        nxt.configure(cfg)
        nxt._z = np.exp(1j * (nxt.omega * t + nxt.phase))
        self._next = nxt
        self._alpha, self._beta = 1.0, 0.0
        self.active = self.active or nxt.active     # a ramp up from a calm sea moves the hull from its start

    def blend(self, f: float, cfg: WavesConfig) -> None:
        """The ramp's weights at fraction f: 4·std(ζ) = cfg.hs (the interpolated Hs)."""
        if self._next is None:
            return
        self._alpha, self._beta = blend_weights(f, self.cfg.hs, self._next.cfg.hs, cfg.hs)
        self.direction = math.radians(cfg.direction_deg)

    def finish_blend(self) -> None:
        """The ramp is over: the target sea is the sea."""
        nxt = self._next
        if nxt is None:
            return
        self.__dict__.update(nxt.__dict__)
        self._next, self._alpha, self._beta = None, 1.0, 0.0

    def advance(self, dt: float) -> None:
        """Step the phasors by dt: one complex multiply per component instead of an exp.
        Rounding drift is ~1e-16 per step; the loop re-evaluates from t periodically."""
        nxt = self._next
        if nxt is not None:
            if dt != nxt._dt:
                nxt._dt, nxt._rot = dt, np.exp(1j * nxt.omega * dt)
            nxt._z = nxt._z * nxt._rot
        elif not self.active:
            return
        if dt != self._dt:
            self._dt, self._rot = dt, np.exp(1j * self.omega * dt)
        self._set(self._z * self._rot)

    def _set(self, z: np.ndarray) -> None:
        self._z = z
        sums = self._w @ z
        if self._next is not None:
            sums = self._alpha * sums + self._beta * (self._next._w @ self._next._z)
        zeta, disp, vel, acc, slope = sums.tolist()
        # Rows against e^{jθ}: ζ = Re Σa, displacement Im Σa_m (a_m: rolled-off motion amplitude),
        # its derivatives Re Σa_mω and −Im Σa_mω², slope Im Σak.
        self.elevation, self.disp, self.vel, self.acc, self.slope = (
            zeta.real, disp.imag, vel.real, -acc.imag, slope.imag)
        # Drift: |Σ a_k e^{jθ_k}|², the squared envelope of the elevation.
        self.drift = self.cfg.drift_coefficient * (zeta.real ** 2 + zeta.imag ** 2) if self.cfg.drift else 0.0

    def wf_motion(self, psi: float) -> tuple[tuple, tuple, tuple]:
        """WF position (Earth: N, E, ψ), velocity and acceleration (body: u, v, r) at heading ψ."""
        if not (self.active and self.cfg.wf_motion):
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        rel = self.direction - psi           # propagation direction seen from the hull
        gx = self.cfg.rao_surge * math.cos(rel)
        gy = self.cfg.rao_sway * math.sin(rel)
        gr = self.cfg.rao_yaw * math.sin(2.0 * rel)
        c, s = math.cos(psi), math.sin(psi)
        d = self.disp
        v, a = self.vel, self.acc
        return ((c * gx * d - s * gy * d, s * gx * d + c * gy * d, gr * d),
                (gx * v, gy * v, gr * v), (gx * a, gy * a, gr * a))

    def drift_force_n(self) -> tuple[float, float]:
        """Slowly varying drift force in the Earth frame, along the propagation direction."""
        return self.drift * math.cos(self.direction), self.drift * math.sin(self.direction)
