"""A full-scale vessel in a seaway for the simulation loop: Fossen's (2005) unified model with its wave loads.

`Simulation` runs a vessel whose file names `hydro` data on this plant instead of the 3-DOF model
(docs/theory/vessel-and-environment.md §7):

- `SeawayHull`: the 6-DOF `UnifiedPlant` (zero speed, eqs. (140)-(144)) behind the loop's 3-DOF interface.
  The thrusters' τ = [X, Y, N] acts at the thrust depth z_t below the origin: K = −z_t Y, M = z_t X (the
  moments of (2.59)-(2.60)). The current enters through the damping on the relative velocity,
  D(ν − ν_c) = Dν − Dν_c, so τ_c = D ν_c with ν_c = Rᵀ(ψ) v_c (2.70), and the fluid memory is driven by
  ν − ν_c too (a hull drifting with the water radiates nothing; the fitted memory has a small DC gain, so
  driving it with ν alone would hold her back).
- `SeawayWaves`: first-order and drift loads from the data's force RAOs (sim.plant.environment.wave_loads)
  behind the interface of the kinematic `Waves`: the hull's wave-frequency motion comes out of the plant, so
  there is no kinematic WF motion and no separate drift force. A sea-state ramp cross-fades two seas with
  the same weights as `Waves` (first order ∝ amplitude, drift ∝ amplitude², cross terms left out).
- Heave, roll and pitch for the view and the IMU are the plant's own (`SeawayAttitude`).
"""
from __future__ import annotations

import math

import numpy as np

from sim.config import VESSEL_DIR, NotForVessel, Vessel
from sim.config import Waves as WavesConfig
from sim.hydro.data import HydroData
from sim.plant.environment.wave_loads import WaveLoads
from sim.plant.environment.waves import blend_weights
from sim.plant.unified import UnifiedPlant

_DATA: dict[str, HydroData] = {}


def hydro_data(vessel: Vessel) -> HydroData:
    """The vessel's hydrodynamic data, loaded once per process."""
    path = str(VESSEL_DIR / vessel.hydro)
    if path not in _DATA:
        _DATA[path] = HydroData.load(path)
    return _DATA[path]


def check_peak_period(tp: float, data: HydroData) -> None:
    """The spectrum's band 0.4-4 ω_p must overlap the data's frequencies (WaveLoads.jonswap_sea)."""
    lo, hi = 2 * math.pi * 0.4 / data.freqs[-1], 2 * math.pi * 4.0 / data.freqs[0]
    if not lo < tp < hi:
        raise NotForVessel(f"waves.tp: {tp:g} s is outside the allowed range ({lo:.3g}, {hi:.4g}) s for this vessel's "
                         f"wave data ({data.freqs[0]:.3g}-{data.freqs[-1]:.3g} rad/s)")


class SeawayWaves:
    """The scenario's sea as loads on the 6-DOF hull; elevation at the origin for the view."""

    def __init__(self, cfg: WavesConfig, rng: np.random.Generator, data: HydroData):
        self.rng, self.data = rng, data
        self._next: SeawayWaves | None = None
        self._alpha, self._beta = 1.0, 0.0
        self.t = 0.0
        self.configure(cfg)

    def configure(self, cfg: WavesConfig) -> None:
        if cfg.hs > 0.0:
            check_peak_period(cfg.tp, self.data)
        self.cfg = cfg
        self.direction = math.radians(cfg.direction_deg)
        self.active = cfg.hs > 0.0
        # one draw per configuration with a sea, in a fixed order: deterministic per seed and command log
        if self.active:
            self.loads = WaveLoads.jonswap_sea(self.data, cfg.hs, 2 * math.pi / cfg.tp, self.direction, self.rng,
                                               n_freq=cfg.n_components, gamma=cfg.gamma, drift=cfg.drift)
        else:
            self.loads = WaveLoads(self.data, [1.0], [0.0], [self.direction], [0.0], drift=False)
        self.elevation = self.slope = self.drift = 0.0

    def update(self, t: float) -> None:
        self.t = t
        self.elevation = self._weighted(lambda w: w.loads.elevation(t, None))

    def advance(self, dt: float) -> None:
        self.update(self.t + dt)

    def _weighted(self, f):
        out = f(self)
        if self._next is not None:
            out = self._alpha * out + self._beta * f(self._next)
        return out

    def tau(self, psi: float, first_order: bool = True) -> np.ndarray:
        """6-DOF wave load [N, N m] at the present time and heading ψ (first_order=False: the drift alone)."""
        if not self.active and self._next is None:
            return np.zeros(6)
        t = self.t
        if self._next is None and first_order:
            return self.loads.tau(t, psi)
        a, b = self._alpha, self._beta      # first order ∝ amplitude, drift ∝ its square
        out = _cross_fade(self.loads, a, t, psi, first_order)
        return out if self._next is None else out + _cross_fade(self._next.loads, b, t, psi, first_order)

    def wf_motion(self, psi: float):
        zero = (0.0, 0.0, 0.0)
        return zero, zero, zero           # the plant's own motion carries it

    def drift_force_n(self) -> tuple[float, float]:
        return 0.0, 0.0                   # in tau()

    # ---- a sea-state ramp, as in Waves
    def start_blend(self, cfg: WavesConfig, t: float) -> None:
        nxt = SeawayWaves.__new__(SeawayWaves)
        nxt.rng, nxt.data, nxt._next, nxt._alpha, nxt._beta, nxt.t = self.rng, self.data, None, 1.0, 0.0, t
        nxt.configure(cfg)
        self._next = nxt
        self._alpha, self._beta = 1.0, 0.0
        self.active = self.active or nxt.active

    def blend(self, f: float, cfg: WavesConfig) -> None:
        if self._next is None:
            return
        self._alpha, self._beta = blend_weights(f, self.cfg.hs, self._next.cfg.hs, cfg.hs)
        self.direction = math.radians(cfg.direction_deg)

    def finish_blend(self) -> None:
        nxt = self._next
        if nxt is None:
            return
        t = self.t
        self.__dict__.update(nxt.__dict__)
        self.t, self._next, self._alpha, self._beta = t, None, 1.0, 0.0


def _cross_fade(loads: WaveLoads, k: float, t: float, psi: float, first_order: bool = True) -> np.ndarray:
    loads._update_heading(psi)
    z = np.exp(1j * (loads.omega_e * t + loads.phase))
    out = k * (loads._Fa @ z).real if first_order else np.zeros(6)
    if loads.drift_on:
        out = out + k * k * ((loads._ds @ z) * np.conj(loads._dr @ z)).real
    return out


class SeawayAttitude:
    """Heave, roll, pitch and their rates from the 6-DOF state (the Attitude interface)."""

    def __init__(self, hull: SeawayHull):
        self.hull = hull

    def step(self, *args) -> None:
        """Nothing to integrate: the plant carries these DOFs."""

    @property
    def heave(self) -> float:
        return float(self.hull.plant.x[2])

    @property
    def roll(self) -> float:
        return float(self.hull.plant.x[3])

    @property
    def pitch(self) -> float:
        return float(self.hull.plant.x[4])

    @property
    def lf(self) -> tuple[float, float, float]:
        return self.heave, self.roll, self.pitch

    @property
    def rates(self) -> tuple[float, float, float]:
        nu = self.hull.plant.x
        return float(nu[8]), float(nu[9]), float(nu[10])


class SeawayHull:
    """The unified plant behind `step(x, tau, vc_n, h) -> (x_next, ν̇)` with x = (N, E, ψ, u, v, r)."""

    def __init__(self, vessel: Vessel, waves: SeawayWaves):
        self.vessel = vessel
        self.waves = waves
        self.plant = UnifiedPlant.from_hydro(hydro_data(vessel))
        self.z_t = vessel.hydrostatics.z_thrust
        self.D = self.plant.pm.D
        self.attitude = SeawayAttitude(self)

    def set_horizontal(self, x) -> None:
        """Place the hull at η = (N, E, ψ) with ν = (u, v, r); the other DOFs at rest."""
        p = self.plant.x
        p[0], p[1], p[5], p[6], p[7], p[11] = x

    def forces(self, tau, nu_c, psi: float) -> np.ndarray:
        """τ (6) for the thrusters' and the 3-DOF environment's τ = [X, Y, N], the current and the waves."""
        X, Y, N = tau
        return np.array([X, Y, 0.0, -self.z_t * Y, self.z_t * X, N]) + self.D @ nu_c + self.waves.tau(psi)

    def current_body(self, vc_n) -> np.ndarray:
        """ν_c = Rᵀ(ψ) v_c (2.70), as a 6-DOF velocity."""
        psi = float(self.plant.x[5])
        c, s = math.cos(psi), math.sin(psi)
        return np.array([c * vc_n[0] + s * vc_n[1], -s * vc_n[0] + c * vc_n[1], 0.0, 0.0, 0.0, 0.0])

    def load_at_rest(self, vc_n) -> np.ndarray:
        """What the current and the waves' drift do to the hull held at rest: [X, Y, N] (the operator stress's
        load; the first-order wave loads average out and the DP system does not fight them)."""
        f = self.D @ self.current_body(vc_n) + self.waves.tau(float(self.plant.x[5]), first_order=False)
        return f[[0, 1, 5]]

    def step(self, x, tau, vc_n, h: float):
        psi = float(self.plant.x[5])
        nu_c = self.current_body(vc_n)
        f = self.forces(tau, nu_c, psi)
        self.plant.step(f, np.zeros(6), h, nu_c)
        p = self.plant
        c = p.drive(nu_c)
        c[:6] += p.Minv @ f
        nd = p.rhs(p.x, c)[6:12]           # ν̇ at the new state, inputs held
        self.nu_dot6 = nd
        q = p.x
        return ((float(q[0]), float(q[1]), float(q[5]), float(q[6]), float(q[7]), float(q[11])),
                (float(nd[0]), float(nd[1]), float(nd[5])))
