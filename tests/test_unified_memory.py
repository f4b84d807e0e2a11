"""Fluid memory: kernels (Fossen (2005) eq. (110), Sec. 3.2), fits (130)-(133), passivity, forced oscillation."""
from pathlib import Path

import numpy as np
import pytest

from sim.hydro.data import HydroData
from sim.hydro.identify import (BAND, band_error, from_arrays, kernel_cos, kernel_sin, ss_response)
from sim.plant.unified import UnifiedPlant, zero_speed_model

NPZ = Path(__file__).resolve().parents[1] / "config" / "vessels"


@pytest.fixture(scope="module", params=["supply", "s175"])
def data(request):
    return HydroData.load(NPZ / f"{request.param}-hydro.npz")


def test_kernel_analytic():
    # B − B∞ = β e^{−αω} gives K(t) = (2β/π) α/(α² + t²).
    w = np.linspace(0.0, 40.0, 8001)
    beta, alpha = 3.0, 1.5
    t = np.array([0.0, 0.5, 2.0, 5.0])
    K = kernel_cos(w, beta * np.exp(-alpha * w), t)
    assert np.allclose(K, 2 * beta / np.pi * alpha / (alpha ** 2 + t ** 2), rtol=1e-3)


@pytest.mark.parametrize("dof", [1, 3, 5])
def test_kernel_cosine_and_sine_forms_agree(data, dof):
    # On the fitted (causal) model the two forms of K, from B(ω) = Re D_mem(jω) and from
    # A(ω) − A(∞) = Im D_mem(jω)/ω, agree, and both equal the impulse response C_r e^{A_r t} B_r.
    from scipy.linalg import expm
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


def test_kernel_forms_on_raw_data_are_close(data):
    # On the raw strip-theory data only sway obeys Kramers–Kronig closely (3 %); heave, roll and
    # pitch differ by 20-60 % (docs/unified-model.md §4), which is why the fit targets both parts.
    mem = from_arrays(data.extra, 0)
    w, A, B = data.freqs, data.A[0, :, 1, 1], data.B[0, :, 1, 1]
    t = np.linspace(0.5, 20.0, 40)
    kc, ks = kernel_cos(w, B, t), kernel_sin(w, A, t, mem.a_inf[1, 1])
    assert np.abs(kc - ks).max() / np.abs(kc).max() < 0.05


def test_fits_hurwitz_and_passive(data):
    mem = from_arrays(data.extra, 0)
    Ar, Br, Cr = mem.stacked()
    assert np.linalg.eigvals(Ar).real.max() < 0.0
    w = np.concatenate([np.linspace(0.0, 5.0, 1001), np.geomspace(5.0, 1e3, 200)])
    D = mem.response(w)
    for i in range(6):
        if np.abs(D[:, i, i]).max() > 0:
            assert D[:, i, i].real.min() >= -1e-5 * np.abs(D[:, i, i]).max()   # SLSQP tolerance


def test_fit_within_five_percent_of_target(data):
    # Error: max over 0.2–2 rad/s of |D_mem − K| divided by max over 0.2–2 rad/s of |K|, per pair,
    # with K = [B − B∞] + jω[A − A∞] (B∞ = 0, A∞ identified).
    mem = from_arrays(data.extra, 0)
    w = data.freqs
    for f in mem.fits:
        A, B = data.A[0, :, f.i, f.j], data.B[0, :, f.i, f.j]
        target = B + 1j * w * (A - mem.a_inf[f.i, f.j])
        a, b, c = f.state_space()
        err = band_error(w, target, ss_response(a, b, c, w))
        assert err < 0.05, (f.i + 1, f.j + 1, err)
    assert BAND == (0.2, 2.0)


@pytest.mark.parametrize("k", [8, 18, 26])   # ω ≈ 0.41, 0.60, 0.97 rad/s
def test_forced_oscillation_reproduces_frequency_domain_force(k):
    # ν = sin ωt in heave only: the force M ν̇ + μ must equal A(ω) ν̇ + B(ω) ν (Fossen (2005) (217)-(221)).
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
    from scipy.linalg import expm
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
    # The plant's own RK4 with the memory: drive heave velocity by a constraint-free forced response
    # and check μ against the fit's frequency response at the drive frequency.
    data = HydroData.load(NPZ / "supply-hydro.npz")
    plant = UnifiedPlant.from_hydro(data, memory=True, dofs=[2])
    w = 0.6
    mem = from_arrays(data.extra, 0)
    f = next(x for x in mem.fits if x.i == 2 and x.j == 2)
    H = f.response(np.array([w]))[0]
    dt = 0.02
    mus, nus = [], []
    for m in range(int(150 / dt)):
        tau = np.zeros(6)
        tau[2] = 1e6 * np.cos(w * plant.t)
        plant.step(tau, np.zeros(6), dt)
        mus.append(plant.mu[2])
        nus.append(plant.nu[2])
    mus, nus = np.array(mus[-3000:]), np.array(nus[-3000:])
    # μ and ν are sinusoids at ω: their amplitude ratio is |D_mem(jω)|.
    assert abs(np.ptp(mus) / np.ptp(nus) / abs(H) - 1.0) < 0.02
