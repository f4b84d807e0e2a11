"""The 6-DOF plant: zero-speed limit, equilibrium, energy, decay periods (Fossen (2005) (134)-(144))."""
import math
from pathlib import Path

import numpy as np
import pytest

from sim.hydro.data import HydroData
from sim.plant.unified import UnifiedPlant, forward_speed_model, zero_speed_model

NPZ = Path(__file__).resolve().parents[1] / "config" / "vessels"


@pytest.fixture(scope="module")
def supply():
    return HydroData.load(NPZ / "supply-hydro.npz")


@pytest.fixture(scope="module")
def s175():
    return HydroData.load(NPZ / "s175-hydro.npz")


def test_forward_speed_at_zero_equals_zero_speed_model(s175):
    a, b = forward_speed_model(s175, 0.0), zero_speed_model(s175)
    for name in ("M", "D", "G", "C_lin", "Ar", "Br", "Cr", "nu_bar"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_forward_speed_terms(s175):
    U = float(s175.velocities[2])
    pm = forward_speed_model(s175, U)
    m = s175.MRB[0, 0]
    # C_RB = U M_RB L* (under (103)): column 6 carries U m in sway, column 5 −U m in heave.
    assert math.isclose(pm.C_lin[1, 5], U * m, rel_tol=1e-12)
    assert math.isclose(pm.C_lin[2, 4], -U * m, rel_tol=1e-12)


def test_equilibrium_at_forward_speed(s175):
    U = float(s175.velocities[1])
    p = UnifiedPlant.from_hydro(s175, U=U)
    tau = p.tau_bar
    for _ in range(500):
        p.step(tau, np.zeros(6), 0.05)
    assert np.abs(p.nu - p.pm.nu_bar).max() < 1e-9
    assert abs(p.eta[0] - U * p.t) < 1e-6


def test_energy_conserved_without_damping(supply):
    # D = μ = τ = 0, small motion: ½νᵀMν + ½ηᵀGη stays constant over 10 periods of the slowest mode.
    p = UnifiedPlant.from_hydro(supply, memory=False, damping=False, coriolis_model="nonlinear")
    p.x[2], p.x[3], p.x[4] = 0.01, 0.002, 0.0005   # m, rad, rad
    p.x[6 + 1] = 0.001
    e0 = p.energy()
    T = 2 * math.pi * math.sqrt(p.pm.M[3, 3] / p.pm.G[3, 3])
    dt = 0.05
    es = []
    for _ in range(int(10 * T / dt)):
        p.step(np.zeros(6), np.zeros(6), dt)
        es.append(p.energy())
    assert np.abs(np.array(es) / e0 - 1.0).max() < 1e-3


def test_damping_dissipates(supply):
    p = UnifiedPlant.from_hydro(supply, memory=True)
    p.x[2], p.x[3] = 0.5, 0.05
    e0 = p.energy()
    for _ in range(2000):
        p.step(np.zeros(6), np.zeros(6), 0.05)
    assert p.energy() < 0.05 * e0


@pytest.mark.parametrize("dof", [2, 3])
def test_decay_period(supply, dof):
    # One DOF free, no damping or memory: the period is 2π√(M_ii/G_ii).
    p = UnifiedPlant.from_hydro(supply, memory=False, damping=False, dofs=[dof])
    T = 2 * math.pi * math.sqrt(p.pm.M[dof, dof] / p.pm.G[dof, dof])
    p.x[dof] = 0.01
    dt = T / 400
    xs, ts = [], []
    for _ in range(int(5 * T / dt)):
        p.step(np.zeros(6), np.zeros(6), dt)
        xs.append(p.eta[dof])
        ts.append(p.t)
    xs, ts = np.array(xs), np.array(ts)
    up = np.flatnonzero((xs[:-1] < 0) & (xs[1:] >= 0))
    tc = ts[up] - xs[up + 1] * 0 - dt * xs[up + 1] / (xs[up + 1] - xs[up])   # interpolated crossings
    period = np.diff(tc).mean()
    assert abs(period / T - 1.0) < 0.01


def test_deterministic(supply):
    def run():
        p = UnifiedPlant.from_hydro(supply)
        p.x[3] = 0.1
        for k in range(300):
            p.step(np.array([0, 1e5 * math.sin(0.1 * k), 0, 0, 0, 0]), np.zeros(6), 0.05)
        return p.x.copy()
    assert np.array_equal(run(), run())


def test_unknown_coriolis_option_rejected(supply):
    with pytest.raises(ValueError, match="coriolis_model"):
        UnifiedPlant.from_hydro(supply, coriolis_model="quadratic")


def test_speed_without_data_rejected(supply):
    with pytest.raises(ValueError, match="U: "):
        UnifiedPlant.from_hydro(supply, U=3.0)


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_compiled_rhs_equals_the_matrix_form(supply, model):
    """The kernel's scalar J(Θ)ν and C_RB(ν)ν against J (94) and the skew-symmetric C_RB of kinematics.py."""
    from sim.plant.kinematics import coriolis, jacobian
    p = UnifiedPlant.from_hydro(supply, coriolis_model=model)
    rng = np.random.default_rng(3)
    x = p.x.copy()
    x[:12] = rng.normal(size=12) * [5, 5, 1, 0.2, 0.2, 3, 2, 1, 0.5, 0.1, 0.1, 0.1]
    x[12:] = rng.normal(size=p.n_mem)
    c = np.concatenate([rng.normal(size=6), p.c0[6:]])
    want = np.concatenate([jacobian(x[:6]) @ x[6:12], p.F @ x + c])
    if model == "nonlinear":
        want[6:12] -= p.Minv @ (coriolis(p.pm.M_RB, x[6:12]) @ x[6:12])
    assert np.allclose(p.rhs(x, c), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_the_euler_singularity_is_refused_and_the_state_kept(supply):
    p = UnifiedPlant.from_hydro(supply)
    p.x[4] = math.radians(89.5)
    before = p.x.copy()
    with pytest.raises(ValueError, match=r"theta: 89\.5° is at the Euler singularity"):
        p.step(np.zeros(6), np.zeros(6), 0.05)
    assert np.array_equal(p.x, before) and p.t == 0.0
