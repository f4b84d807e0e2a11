"""Wave loads as forces (Fossen (2005) eqs. (33), (75)), JONSWAP, spreading, the data conventions."""
import math
from pathlib import Path

import numpy as np
import pytest

from sim.hydro.data import HydroData
from sim.plant.environment.wave_loads import WaveLoads, encounter_frequency, spreading
from sim.plant.environment.waves import jonswap
from sim.plant.unified import UnifiedPlant

NPZ = Path(__file__).resolve().parents[1] / "config" / "vessels"


@pytest.fixture(scope="module")
def supply():
    return HydroData.load(NPZ / "supply-hydro.npz")


def test_encounter_frequency():
    assert math.isclose(encounter_frequency(0.56, 5.0, math.pi), 0.7198, abs_tol=5e-5)
    assert encounter_frequency(0.56, 0.0, 1.0) == 0.56
    assert encounter_frequency(0.56, 5.0, 0.0) < 0.56        # β = 0: following seas


def test_jonswap_normalisation():
    w = np.linspace(0.01, 6.0, 60000)
    S = jonswap(w, 5.0, 2 * math.pi / 0.56, 3.3)
    m0 = np.trapezoid(S, w)
    assert abs(4 * math.sqrt(m0) / 5.0 - 1.0) < 0.02


def test_spreading_normalised():
    th = np.linspace(-math.pi, math.pi, 20001)
    assert math.isclose(np.trapezoid(spreading(th, 4), th), 1.0, rel_tol=1e-6)
    assert spreading(np.array([0.0]), 1)[0] == pytest.approx(2 / math.pi)   # s = 1: (2/π) cos²θ


def test_sea_state_variance(supply):
    rng = np.random.default_rng(1)
    sea = WaveLoads.jonswap_sea(supply, 5.0, 0.56, 0.0, rng, n_freq=80, n_dir=9)
    assert abs(4 * math.sqrt(np.sum(sea.amp ** 2) / 2) / 5.0 - 1.0) < 0.02


@pytest.mark.parametrize("k", [12, 20])
def test_one_dof_sway_steady_amplitude(supply, k):
    # Regular beam wave, sway alone: |v| = ζ_a |F| ω / |−ω²(m + A) + jω(B + B_v)|.
    w = supply.freqs[k]
    sea = WaveLoads.regular(supply, w, 1.0, math.pi / 2)
    p = UnifiedPlant.from_hydro(supply, dofs=[1])
    dt = 0.02
    vs = []
    for _ in range(int(600 / dt)):
        p.step(np.zeros(6), sea.tau(p.t), dt)
        vs.append(p.nu[1])
    v_amp = np.ptp(vs[-int(3 * 2 * math.pi / w / dt):]) / 2
    F = abs(supply.force_rao[0, 1, k, 9])
    m, A, B = supply.MRB[1, 1], supply.A[0, k, 1, 1], supply.B[0, k, 1, 1]
    Bv = p.pm.D[1, 1]
    want = F * w / abs(-w ** 2 * (m + A) + 1j * w * (B + Bv))
    assert abs(v_amp / want - 1.0) < 0.02


def test_convention_heave_closes_at_origin(supply):
    # Heave equation of the data, at O, with e^{+jωt}: Z X = F to 1e-4 (docs/unified-model.md §2).
    for k in (5, 15, 25):
        for h in (0, 9, 18):
            w = supply.freqs[k]
            Z = -w ** 2 * (supply.MRB + supply.A[0, k]) + 1j * w * (supply.B[0, k] + supply.Bv[k]) + supply.C
            r = Z @ supply.motion_rao[:, k, h] - supply.force_rao[0, :, k, h]
            assert abs(r[2]) < 1e-4 * abs(supply.force_rao[0, 2, k, h])


def test_convention_heading_and_signs(supply):
    # β = 90°: waves travel to starboard, the mean sway drift is positive; β = 180° head seas push astern.
    assert (supply.drift[0, 1, 5:, 9] > 0).all()
    assert (supply.drift[0, 0, 5:, 18] < 0).all()
    # Long beam waves: the sway force leads the elevation by 90° (front slope), heave (z down) is in
    # anti-phase; heave RAO → 1.
    F = supply.force_rao[0, :, 0, 9]
    assert abs(np.angle(F[1] * np.exp(-1j * math.pi / 2))) < 0.05
    assert abs(np.angle(-F[2])) < 0.05
    assert abs(abs(supply.motion_rao[2, 0, 9]) - 1.0) < 0.01


def test_drift_mean(supply):
    rng = np.random.default_rng(3)
    sea = WaveLoads.jonswap_sea(supply, 3.0, 0.6, math.pi / 2, rng, n_freq=40)
    ts = np.arange(0.0, 3000.0, 0.5)
    fy = np.array([sea.tau(t)[1] for t in ts[::4]])
    mean = sea.mean_drift()[1]
    assert mean > 0
    # The first-order part is zero-mean; the drift's slow part averages to Σ a² T.
    assert abs(fy.mean() / mean - 1.0) < 0.3
