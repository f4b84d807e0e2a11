"""Waves, drift, wind and current against hand-derivable numbers (docs/theory/vessel-and-environment.md §3)."""
import math

import numpy as np
import pytest

from sim.config import Waves as WavesConfig
from sim.config import Wind as WindConfig
from sim.plant.environment.waves import Waves, jonswap
from sim.plant.environment.wind import wind_load


def rng(seed=0):
    return np.random.Generator(np.random.PCG64(seed))


def record(cfg, seconds=1800.0, h=0.05, seed=1):
    w = Waves(cfg, rng(seed))
    t = np.arange(0.0, seconds, h)
    zeta, drift, disp = np.empty_like(t), np.empty_like(t), np.empty_like(t)
    for i, ti in enumerate(t):
        w.update(ti)
        zeta[i], drift[i], disp[i] = w.elevation, w.drift, w.disp
    return t, zeta, drift, disp, w


def test_jonswap_integrates_to_hs():
    w = np.linspace(0.05, 80.0, 400000)
    m0 = np.trapezoid(jonswap(w, 0.02, 0.75, 3.3), w)
    assert 4.0 * math.sqrt(m0) == pytest.approx(0.02, rel=0.02)
    # Fossen-paper test case: Hs = 5 m, ω_p = 0.56 rad/s.
    w = np.linspace(0.01, 10.0, 400000)
    assert 4.0 * math.sqrt(np.trapezoid(jonswap(w, 5.0, 2 * math.pi / 0.56, 3.3), w)) == pytest.approx(5.0, rel=0.02)


def test_realised_record_has_hs_and_peak():
    cfg = WavesConfig(hs=0.02, tp=0.75, gamma=3.3)
    t, zeta, _, disp, _ = record(cfg)
    assert 4.0 * zeta.std() == pytest.approx(0.02, rel=0.05)
    spec = np.abs(np.fft.rfft(zeta)) ** 2
    f = np.fft.rfftfreq(len(zeta), 0.05)
    smooth = np.convolve(spec, np.ones(301) / 301, mode="same")
    assert 2 * math.pi * f[np.argmax(smooth)] == pytest.approx(2 * math.pi / 0.75, rel=0.08)
    # WF displacement has zero mean (like h(s) in (4.8), zero DC gain).
    assert abs(disp.mean()) < 0.02 * disp.std()


def test_drift_single_component_is_constant():
    cfg = WavesConfig(hs=0.02, n_components=1, drift_coefficient=700.0)
    _, _, drift, _, w = record(cfg, seconds=20.0)
    assert drift == pytest.approx(np.full_like(drift, 700.0 * w.amp[0] ** 2), rel=1e-9)


def test_drift_two_components_beat_at_difference_frequency():
    cfg = WavesConfig(hs=0.02, n_components=2, drift_coefficient=700.0)
    t, _, drift, _, w = record(cfg, seconds=400.0, h=0.02)
    dw = abs(w.omega[1] - w.omega[0])
    spec = np.abs(np.fft.rfft(drift - drift.mean()))
    f = np.fft.rfftfreq(len(drift), 0.02)
    assert 2 * math.pi * f[np.argmax(spec)] == pytest.approx(dw, rel=0.02)
    assert drift.mean() == pytest.approx(700.0 * np.sum(w.amp ** 2), rel=0.01)


def test_jonswap_drift_mean_and_envelope_statistics():
    # f = H_W |Σ a_k e^{jθ_k}|² is H_W times the squared wave envelope. For a Gaussian sea the
    # envelope is Rayleigh, so f/mean is exponential: P(f > x·mean) = e^{-x}.
    cfg = WavesConfig(hs=0.02, tp=0.75, drift_coefficient=700.0)
    _, _, drift, _, w = record(cfg, seconds=3600.0, h=0.1)
    mean = 700.0 * np.sum(w.amp ** 2)
    assert drift.mean() == pytest.approx(mean, rel=0.05)
    for x in (1.0, 2.0, 3.0):
        assert np.mean(drift > x * mean) == pytest.approx(math.exp(-x), rel=0.2)


def test_wind_quadratic_in_speed_and_zero_angle():
    cfg = WindConfig(speed=2.0)
    a = np.array(wind_load(cfg, 2.0, 0.3, 1.0, 0.0, 0.0, 1.255))
    b = np.array(wind_load(cfg, 4.0, 0.3, 1.0, 0.0, 0.0, 1.255))
    assert b == pytest.approx(4.0 * a)
    # ψ = ψ_w, u = 0: γ_r = 0, the wind pushes straight ahead with no side force or moment.
    x, y, n = wind_load(cfg, 3.0, 0.7, 0.7, 0.0, 0.0, 1.255)
    assert x == pytest.approx(0.5 * cfg.rho_air * 9.0 * cfg.cx * cfg.area_frontal)
    assert y == pytest.approx(0.0, abs=1e-15) and n == pytest.approx(0.0, abs=1e-15)


def test_phasor_stepping_matches_direct_evaluation():
    cfg = WavesConfig(hs=0.02, tp=0.75)
    a, b = Waves(cfg, rng(4)), Waves(cfg, rng(4))
    a.update(0.0)
    for _k in range(1, 5001):
        a.advance(0.02)
    b.update(5000 * 0.02)
    assert a.elevation == pytest.approx(b.elevation, abs=1e-12)
    assert a.acc == pytest.approx(b.acc, abs=1e-10)


def test_wf_velocity_and_acceleration_are_derivatives_of_displacement():
    cfg = WavesConfig(hs=0.02, tp=0.75)
    w = Waves(cfg, rng(2))
    h, t0 = 1e-4, 12.3
    vals = []
    for t in (t0 - h, t0, t0 + h):
        w.update(t)
        vals.append((w.disp, w.vel, w.acc))
    (d0, _, _), (d1, v1, a1), (d2, _, _) = vals
    assert (d2 - d0) / (2 * h) == pytest.approx(v1, rel=1e-6)
    assert (d2 - 2 * d1 + d0) / h ** 2 == pytest.approx(a1, rel=1e-4)


def test_rao_rolloff_keeps_peak_and_cuts_short_waves():
    cfg = WavesConfig(hs=0.02, tp=0.75, rao_rolloff=4.0)
    w = Waves(cfg, rng(3))
    shape = w._w[1] / w.amp
    wp = 2 * math.pi / 0.75
    assert np.interp(wp, w.omega, shape) == pytest.approx(1.0, rel=0.01)
    assert shape[w.omega > 2.5 * wp].max() < 0.06
    flat = Waves(WavesConfig(hs=0.02, tp=0.75, rao_rolloff=0.0), rng(3))
    assert np.array_equal(flat._w[1], flat.amp)
