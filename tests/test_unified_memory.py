"""Fluid memory: kernels (Fossen (2005) eq. (110), Sec. 3.2), Ogilvie's A(∞) (220), the fits (130)-(133),
passivity, forced oscillation (217)-(221), and the forward-speed memory (108)."""
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from sim.hydro.data import HydroData
from sim.hydro.identify import (
    BAND,
    ZETA_MIN,
    band_error,
    forward_speed_target,
    from_arrays,
    kernel_cos,
    kernel_sin,
    kramers_kronig,
    ogilvie_a_inf,
    ss_response,
)
from sim.plant.unified import UnifiedPlant, zero_speed_model

NPZ = Path(__file__).resolve().parents[1] / "config" / "vessels"


@pytest.fixture(scope="module", params=["supply", "s175"])
def data(request):
    return HydroData.load(NPZ / f"{request.param}-hydro.npz")


def causal_pair(w):
    """K(s) = r1/(s + a1) + [r2/(s − p) + c.c.]: B = Re K(jω), A − A(∞) = Im K(jω)/ω, and K(t) exactly."""
    r1, a1, p, r2 = 2.0, 0.4, complex(-0.3, 0.8), complex(0.5, -0.7)
    s = 1j * np.asarray(w)
    H = r1 / (s + a1) + r2 / (s - p) + np.conj(r2) / (s - np.conj(p))
    return H, lambda t: r1 * np.exp(-a1 * t) + 2.0 * (r2 * np.exp(p * t)).real


def test_kernel_analytic():
    # B − B∞ = β e^{−αω} gives K(t) = (2β/π) α/(α² + t²).
    w = np.linspace(0.0, 40.0, 8001)
    beta, alpha = 3.0, 1.5
    t = np.array([0.0, 0.5, 2.0, 5.0])
    K = kernel_cos(w, beta * np.exp(-alpha * w), t)
    assert np.allclose(K, 2 * beta / np.pi * alpha / (alpha ** 2 + t ** 2), rtol=1e-3)


def test_kernel_cosine_and_sine_forms_agree_on_a_causal_pair():
    # (110) from B(ω) and the sine form from A(ω) − A(∞) both give the exact K(t) of a known causal
    # system to 1 % (of max |K|), which checks both integrals and their tails.
    w = np.linspace(0.0, 40.0, 8001)
    H, k_exact = causal_pair(w[1:])
    t = np.linspace(0.5, 20.0, 40)
    kc = kernel_cos(w[1:], H.real, t)
    ks = kernel_sin(w[1:], H.imag / w[1:], t, 0.0)
    scale = np.abs(k_exact(t)).max()
    assert np.abs(kc - k_exact(t)).max() / scale < 0.01
    assert np.abs(ks - k_exact(t)).max() / scale < 0.01
    assert np.abs(kc - ks).max() / scale < 0.01


def test_kramers_kronig_and_ogilvie_analytic():
    # (2/π) PV∫ B(x)/(x² − ω²) dx = A(ω) − A(∞) for the causal pair (to 0.1 % on a fine grid); Ogilvie's
    # (220) then returns the A(∞) that was put in to 1 %, from 36 points over 0.1–3.14 rad/s as in ShipX.
    w = np.linspace(0.02, 20.0, 1000)
    H, _ = causal_pair(w)
    dA = kramers_kronig(w, H.real, w, tail_power=2.0)
    m = (w > 0.2) & (w < 5.0)
    assert np.abs(dA[m] - H.imag[m] / w[m]).max() / np.abs(H.imag / w).max() < 1e-3
    w = np.geomspace(0.1, 3.14, 36)
    H, _ = causal_pair(w)
    a_inf = 7.0
    est, _ = ogilvie_a_inf(w, a_inf + H.imag / w, H.real)
    assert abs(est - a_inf) / a_inf < 0.01


@pytest.mark.parametrize("dof", [1, 3, 5])
def test_kernel_cosine_and_sine_forms_agree_on_the_fits(data, dof):
    # On the fitted (causal) model the two forms of K, from B(ω) = Re D_mem(jω) and from
    # A(ω) − A(∞) = Im D_mem(jω)/ω, agree, and both equal the impulse response C_r e^{A_r t} B_r.
    mem = from_arrays(data.extra, 0)
    f = next(x for x in mem.fits if x.i == dof and x.j == dof)
    w = np.linspace(0.01, 60.0, 12000)
    H = f.response(w)
    t = np.linspace(0.5, 20.0, 25)
    kc = kernel_cos(w, H.real, t)
    ks = kernel_sin(w, H.imag / w, t, 0.0)
    a, b, c = f.state_space()
    k_exact = np.array([c @ expm(a * x) @ b for x in t])
    scale = np.abs(k_exact).max()
    assert np.abs(kc - ks).max() / scale < 0.01
    assert np.abs(kc - k_exact).max() / scale < 0.01


def test_raw_data_obey_kramers_kronig_except_heave_and_pitch(data):
    # What the raw strip-theory data allow (docs/unified-model.md §4): Ogilvie's per-frequency A(∞)
    # is flat (a causal pair) in sway, roll and yaw, but drifts by > 15 % over the band in heave and
    # pitch, so no causal model reproduces both A and B there exactly. In the time domain the two
    # forms of K agree to 5 % in sway on the raw data.
    w = data.freqs
    m = (w >= BAND[0]) & (w <= BAND[1])
    spread = {}
    for i in range(1, 6):
        a_inf, est = ogilvie_a_inf(w, data.A[0, :, i, i], data.B[0, :, i, i])
        spread[i] = np.ptp(est[m]) / abs(a_inf)
    assert max(spread[1], spread[3], spread[5]) < 0.03
    assert min(spread[2], spread[4]) > 0.15
    a_inf = from_arrays(data.extra, 0).a_inf[1, 1]
    t = np.linspace(0.5, 20.0, 40)
    kc, ks = kernel_cos(w, data.B[0, :, 1, 1], t), kernel_sin(w, data.A[0, :, 1, 1], t, a_inf)
    assert np.abs(kc - ks).max() / np.abs(kc).max() < 0.05


def test_a_inf_is_ogilvies_estimate(data):
    mem = from_arrays(data.extra, 0)
    for f in mem.fits:
        want = ogilvie_a_inf(data.freqs, data.A[0, :, f.i, f.j], data.B[0, :, f.i, f.j])[0]
        assert f.a_inf == pytest.approx(want, rel=1e-9, abs=1e-9 * abs(mem.a_inf).max())


def test_fits_hurwitz_damped_and_passive(data):
    # Every pole stable with damping ratio ≥ ZETA_MIN; Re D_mem(jω) positive semidefinite (the 6×6
    # matrix, so the memory only dissipates) on a dense grid, diagonal entries ≥ 0.
    mem = from_arrays(data.extra, 0)
    Ar, Br, Cr = mem.stacked()
    lam = np.linalg.eigvals(Ar)
    assert lam.real.max() < 0.0
    assert (-lam.real / np.abs(lam)).min() > ZETA_MIN - 1e-9
    w = np.concatenate([np.linspace(0.0, 5.0, 1001), np.geomspace(5.0, 1e3, 200)])
    R = mem.response(w).real
    diag = np.abs(np.diagonal(R, axis1=1, axis2=2)).max(axis=0)
    s = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), 0.0)
    S = np.outer(s, s)
    assert (np.diagonal(R, axis1=1, axis2=2) >= 0.0).all()
    assert np.linalg.eigvalsh(R * S).min() >= 0.0


def test_fit_within_five_percent_of_target(data):
    # Error: max over 0.2–2 rad/s of |D_mem − K| divided by max over 0.2–2 rad/s of |K|, per pair,
    # with K = [B − B∞] + jω[A − A∞] (B∞ = 0, A∞ by Ogilvie), from the stored state-space models.
    mem = from_arrays(data.extra, 0)
    w = data.freqs
    assert len(mem.fits) == 14
    for f in mem.fits:
        A, B = data.A[0, :, f.i, f.j], data.B[0, :, f.i, f.j]
        target = B + 1j * w * (A - mem.a_inf[f.i, f.j])
        a, b, c = f.state_space()
        err = band_error(w, target, ss_response(a, b, c, w))
        assert err < 0.05, (f.i + 1, f.j + 1, err)
        assert err == pytest.approx(f.err, abs=1e-9)
    assert BAND == (0.2, 2.0)


def test_forward_speed_memory_fits_its_causal_target():
    # U > 0: the memory fits Ñ(ω) − Ñ(∞) + jω KK[Ñ − Ñ(∞)] (the frequency response of the kernel (110))
    # within 5 % at one speed of the S-175.
    data = HydroData.load(NPZ / "s175-hydro.npz")
    v = 2
    U, w = float(data.velocities[v]), data.freqs
    mem = from_arrays(data.extra, v)
    R, kk = forward_speed_target(w, data.A[v], data.B[v], U, from_arrays(data.extra, 0).a_inf)
    assert len(mem.fits) == 14
    for f in mem.fits:
        err = band_error(w, R[:, f.i, f.j] + 1j * w * kk[:, f.i, f.j], f.response(w))
        assert err < 0.05, (f.i + 1, f.j + 1, err)


@pytest.mark.parametrize("k", [8, 18, 26])   # ω ≈ 0.41, 0.60, 0.97 rad/s
def test_forced_oscillation_reproduces_frequency_domain_force(k):
    # ν = sin ωt in roll only: the force [M_RB + A(∞)] ν̇ − M_RB ν̇ + μ must equal A(ω) ν̇ + B(ω) ν
    # (Fossen (2005) (217)-(221)), μ from the stored fit simulated in time.
    data = HydroData.load(NPZ / "supply-hydro.npz")
    pm = zero_speed_model(data, viscous=False)
    i = 3   # roll: the pair with the largest memory effect on the data's grid
    w = data.freqs[k]
    mem = from_arrays(data.extra, 0)
    f = next(x for x in mem.fits if x.i == i and x.j == i)
    a, b, c = f.state_space()
    dt, T = 0.01, 2 * np.pi / w
    n = int(round(12 * T / dt))
    chi, mu = np.zeros(len(b)), np.zeros(n)
    t = dt * np.arange(n)
    # Exact ZOH of the memory for a sampled input (the plant uses RK4; this isolates the fit).
    Phi = expm(a * dt)
    Gam = np.linalg.solve(a, (Phi - np.eye(len(b))) @ b)
    for m in range(n):
        mu[m] = c @ chi
        chi = Phi @ chi + Gam * np.sin(w * (t[m] + dt / 2))
    force = pm.M[i, i] * w * np.cos(w * t) - data.MRB[i, i] * w * np.cos(w * t) + mu
    want = data.A[0, k, i, i] * w * np.cos(w * t) + data.B[0, k, i, i] * np.sin(w * t)
    last = t > 8 * T
    amp = np.abs(want[last]).max()
    assert np.abs(force[last] - want[last]).max() / amp < 0.05


def test_plant_memory_matches_fit_in_time():
    # The plant's own RK4 with the memory: force heave at ω and check that μ/ν in steady state has the
    # amplitude ratio |D_mem(jω)| of the fit.
    data = HydroData.load(NPZ / "supply-hydro.npz")
    plant = UnifiedPlant.from_hydro(data, memory=True, dofs=[2])
    w = 0.6
    mem = from_arrays(data.extra, 0)
    f = next(x for x in mem.fits if x.i == 2 and x.j == 2)
    H = f.response(np.array([w]))[0]
    dt = 0.02
    mus, nus = [], []
    for _ in range(int(150 / dt)):
        tau = np.zeros(6)
        tau[2] = 1e6 * np.cos(w * plant.t)
        plant.step(tau, np.zeros(6), dt)
        mus.append(plant.mu[2])
        nus.append(plant.nu[2])
    mus, nus = np.array(mus[-3000:]), np.array(nus[-3000:])
    assert abs(np.ptp(mus) / np.ptp(nus) / abs(H) - 1.0) < 0.02
