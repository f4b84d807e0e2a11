"""Wave loads as forces on the 6-DOF plant, from the hydrodynamic data's force RAOs and drift coefficients.

- First order (Fossen (2005) eqs. (32), (33)): τ_i = Σ_k a_k |F_i(ω_k, β_k)| cos(ω_e,k t + ∠F_i + ε_k),
  one term per spectral component, at the encounter frequency ω_e = ω − (U/g) ω² cos β (75).
  β_k = χ_k − ψ is the component's propagation direction relative to the bow (0 = following seas).
  The phase uses ω_e t, exact for constant U and ψ (DP at U = 0: ω_e = ω whatever ψ does).
- Second order: slowly varying drift by Newman's approximation T_jk ≈ sgn·√|T_j T_k|:
  τ_drift,i = Re[(Σ a_k s_k e^{jθ_k}) (Σ a_k √|T_i,k| e^{jθ_k})*] with s_k = sgn(T_i,k)√|T_i,k|; its mean
  is Σ a_k² T_i,k, the mean drift of each component. Difference frequencies only.
- Short-crested seas: directions θ around the mean χ₀ with D(θ) = c_s cos^{2s}(θ − χ₀), |θ − χ₀| < π/2,
  c_s = 2^{2s−1} s!(s−1)!/(π(2s−1)!) (s = 4 by default, the paper's spreading factor).
- Spectrum: JONSWAP (DNV form), reused from sim.plant.environment.waves.
Force RAOs are interpolated linearly in ω and in heading (amplitude and unit phasor separately, so the
interpolation does not shrink the amplitude where the phase turns fast).
"""
from __future__ import annotations

import math

import numpy as np

from sim.hydro.data import HydroData
from sim.plant.environment.waves import jonswap


def encounter_frequency(omega, U: float, beta, g: float = 9.81):
    """ω_e = ω − (U/g) ω² cos β (Fossen (2005) eq. (75)); β = 0 following seas, π head seas."""
    return omega - (U / g) * omega ** 2 * np.cos(beta)


def spreading(theta, s: int = 4) -> np.ndarray:
    """D(θ) = c_s cos^{2s} θ for |θ| < π/2, else 0; ∫D dθ = 1."""
    c = 2.0 ** (2 * s - 1) * math.factorial(s) * math.factorial(s - 1) / (math.pi * math.factorial(2 * s - 1))
    theta = np.asarray(theta, dtype=float)
    return np.where(np.abs(theta) < math.pi / 2, c * np.cos(theta) ** (2 * s), 0.0)


def _interp_freq(table: np.ndarray, w_table: np.ndarray, w: np.ndarray, complex_: bool) -> np.ndarray:
    """Interpolate (6, nf, nh) along frequency at w (clamped to the table's range)."""
    out = np.empty((table.shape[0], len(w), table.shape[2]), dtype=complex if complex_ else float)
    for i in range(table.shape[0]):
        for h in range(table.shape[2]):
            col = table[i, :, h]
            if complex_:
                amp = np.interp(w, w_table, np.abs(col))
                ph = np.interp(w, w_table, np.unwrap(np.angle(col)))
                out[i, :, h] = amp * np.exp(1j * ph)
            else:
                out[i, :, h] = np.interp(w, w_table, col)
    return out


def _interp_heading(grid: np.ndarray, headings: np.ndarray, beta: np.ndarray, complex_: bool) -> np.ndarray:
    """(6, N, nh) on a uniform periodic heading grid -> (6, N) at each component's β."""
    dh = headings[1] - headings[0]
    nh = len(headings)
    x = np.mod(beta - headings[0], 2 * math.pi) / dh
    i0 = np.floor(x).astype(int) % nh
    i1 = (i0 + 1) % nh
    f = x - np.floor(x)
    k = np.arange(grid.shape[1])
    g0, g1 = grid[:, k, i0], grid[:, k, i1]
    if not complex_:
        return (1 - f) * g0 + f * g1
    amp = (1 - f) * np.abs(g0) + f * np.abs(g1)
    ph = (1 - f) * g0 / np.maximum(np.abs(g0), 1e-300) + f * g1 / np.maximum(np.abs(g1), 1e-300)
    return amp * ph / np.maximum(np.abs(ph), 1e-300)


class WaveLoads:
    """Seeded sum of wave components acting on one vessel: `tau(t, psi)` (6,), `elevation(t)`."""

    def __init__(self, data: HydroData, omega, amp, chi, phase, U: float = 0.0, drift: bool = True):
        self.data = data
        self.omega, self.amp, self.chi, self.phase = (np.asarray(x, dtype=float) for x in (omega, amp, chi, phase))
        self.U = float(U)
        self.drift_on = drift
        v = data.speed_index(U)
        self._F = _interp_freq(data.force_rao[v], data.freqs, self.omega, True)       # (6, N, nh)
        self._T = _interp_freq(data.drift[v], data.freqs, self.omega, False)
        self._psi = None

    @classmethod
    def jonswap_sea(cls, data: HydroData, hs: float, wp: float, chi0: float, rng: np.random.Generator,
                    n_freq: int = 60, n_dir: int = 1, s: int = 4, gamma: float = 3.3, U: float = 0.0,
                    drift: bool = True) -> WaveLoads:
        """Components on data's frequency range, n_dir directions over χ₀ ± 90° (long-crested for
        n_dir = 1), random phases; amplitudes a = √(2 S(ω) D(θ) Δω Δθ). Every component has its own
        frequency, jittered within its bin: the record does not repeat, and components of different
        directions never share a frequency (if they did, the sea would not be ergodic: the variance of
        one realisation would depend on how their phases happen to add)."""
        lo, hi = max(data.freqs[0], 0.4 * wp), min(data.freqs[-1], 4.0 * wp)
        dw = (hi - lo) / n_freq
        W = lo + dw * (np.arange(n_freq)[:, None] + rng.uniform(0.0, 1.0, (n_freq, n_dir)))
        S = jonswap(W, hs, 2 * math.pi / wp, gamma)
        if n_dir == 1:
            th, wd = np.zeros(1), np.ones(1)
        else:
            dth = math.pi / n_dir
            th = -math.pi / 2 + dth * (np.arange(n_dir) + 0.5)
            wd = spreading(th, s) * dth
            wd = wd / wd.sum()      # the discrete weights sum to 1: the variance stays Hs²/16
        TH = np.broadcast_to(th[None, :], W.shape)
        A = np.sqrt(2.0 * S * dw * wd[None, :])
        phase = rng.uniform(0.0, 2 * math.pi, W.size)
        return cls(data, W.ravel(), A.ravel(), chi0 + TH.ravel(), phase, U=U, drift=drift)

    @classmethod
    def regular(cls, data: HydroData, omega: float, amplitude: float, chi: float, U: float = 0.0,
                phase: float = 0.0) -> WaveLoads:
        return cls(data, [omega], [amplitude], [chi], [phase], U=U, drift=False)

    HEADING_TOL = math.radians(0.25)   # re-interpolate the 10°-grid RAOs only past this change of ψ

    def _update_heading(self, psi: float) -> None:
        if self._psi is not None and abs(psi - self._psi) < self.HEADING_TOL:
            return
        self._psi = psi
        beta = self.chi - psi
        self.beta = beta
        self.omega_e = encounter_frequency(self.omega, self.U, beta, self.data.g)
        F = _interp_heading(self._F, self.data.headings, beta, True)
        self._Fa = F * self.amp                                     # (6, N) complex
        if self.drift_on:
            T = _interp_heading(self._T, self.data.headings, beta, False)
            r = np.sqrt(np.abs(T)) * self.amp
            self._ds, self._dr = np.sign(T) * r, r

    def tau(self, t: float, psi: float = 0.0) -> np.ndarray:
        """First-order plus drift force about O in body axes [N, N m] at time t and heading ψ."""
        self._update_heading(psi)
        z = np.exp(1j * (self.omega_e * t + self.phase))
        out = (self._Fa @ z).real
        if self.drift_on:
            out = out + ((self._ds @ z) * np.conj(self._dr @ z)).real
        return out

    def mean_drift(self, psi: float = 0.0) -> np.ndarray:
        self._update_heading(psi)
        return (self._ds * self._dr).sum(axis=1) if self.drift_on else np.zeros(6)

    def elevation(self, t: float, psi: float | None = 0.0) -> float:
        """Surface elevation at O; psi None: at the heading of the last load (the encounter frequencies are
        those of the vessel's heading, so asking at ψ = 0 between two loads would re-interpolate twice a step)."""
        if psi is not None or self._psi is None:
            self._update_heading(0.0 if psi is None else psi)
        return float(np.sum(self.amp * np.cos(self.omega_e * t + self.phase)))
