"""3-DOF vessel model against hand-derivable numbers (docs/theory/vessel-and-environment.md §1)."""
import math

import numpy as np
import pytest

from sim.config import load_vessel
from sim.frames import rot as rotation
from sim.plant.vessel import VesselModel, linear_damping, mass_matrix
from sim.simulation import Simulation

V = load_vessel("cybership2")
NO_CURRENT = (0.0, 0.0)


def settle(model, tau, seconds=400.0, h=0.05):
    x = (0.0,) * 6
    for _ in range(int(seconds / h)):
        x, _ = model.step(x, tau, NO_CURRENT, h)
    return np.array(x[3:])


def test_matrices_from_table_e1():
    assert mass_matrix(V) == pytest.approx(np.diag([25.8, 33.8, 2.76]))
    assert linear_damping(V) == pytest.approx(np.array([[2.0, 0, 0], [0, 7.0, 0.1], [0, 0.1, 0.5]]))


@pytest.mark.parametrize("tau,expected", [
    ((1.0, 0.0, 0.0), (0.5, 0.0, 0.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.1433, -0.02865)),
    ((0.0, 0.0, 1.0), (0.0, -0.02865, 2.0057)),
])
def test_steady_state_is_inverse_damping(tau, expected):
    model = VesselModel(V, coriolis=False)
    nu = settle(model, tau)
    exact = np.linalg.solve(linear_damping(V), tau)
    assert nu == pytest.approx(exact, rel=1e-3, abs=1e-9)
    assert nu == pytest.approx(expected, rel=2e-3, abs=1e-9)


def test_surge_free_decay_time_constant():
    model = VesselModel(V, coriolis=False)
    x, h = (0.0, 0.0, 0.0, 0.4, 0.0, 0.0), 0.01
    for _ in range(int(12.9 / h)):
        x, _ = model.step(x, (0.0, 0.0, 0.0), NO_CURRENT, h)
    assert x[3] == pytest.approx(0.4 * math.exp(-2.0 / 25.8 * 12.9), rel=1e-6)
    assert 25.8 / 2.0 == pytest.approx(12.9)


def test_sway_yaw_decay_eigenvalues():
    a = -np.linalg.solve(mass_matrix(V), linear_damping(V))[1:, 1:]
    assert sorted(np.linalg.eigvals(a).real) == pytest.approx([-0.2107, -0.1775], abs=1e-4)


def test_zero_input_nothing_moves():
    sim = Simulation.from_scenario("calm", seed=3).run(10.0)
    assert sim.eta.tolist() == [0.0, 0.0, 0.0] and sim.nu.tolist() == [0.0, 0.0, 0.0]


def test_rotation_is_orthonormal():
    for psi in np.linspace(-4, 4, 9):
        r = rotation(psi)
        assert r.T @ r == pytest.approx(np.eye(3), abs=1e-15)
        assert np.linalg.det(r) == pytest.approx(1.0)


def test_energy_conserved_without_damping_and_decreasing_with_it():
    undamped = V.model_copy(deep=True)
    for f in ("x_u", "y_v", "y_r", "n_v", "n_r"):
        setattr(undamped.damping, f, 0.0)
    model = VesselModel(undamped, coriolis=True)
    x = (0.0, 0.0, 0.0, 0.3, -0.1, 0.2)
    e0 = model.kinetic_energy(x[3:])
    for _ in range(2000):
        x, _ = model.step(x, (0.0, 0.0, 0.0), NO_CURRENT, 0.02)
    assert model.kinetic_energy(x[3:]) == pytest.approx(e0, rel=1e-6)
    # The Coriolis term exchanged energy between axes, so the test is not trivial.
    assert abs(x[3] - 0.3) > 1e-3
    damped = VesselModel(V, coriolis=True, nonlinear_damping=True)
    x = (0.0, 0.0, 0.0, 0.3, -0.1, 0.2)
    e_prev = damped.kinetic_energy(x[3:])
    for _ in range(2000):
        x, _ = damped.step(x, (0.0, 0.0, 0.0), NO_CURRENT, 0.02)
        e = damped.kinetic_energy(x[3:])
        assert e <= e_prev
        e_prev = e


def test_rk4_fourth_order_convergence():
    model = VesselModel(V, coriolis=True, nonlinear_damping=True)
    x0, tau, T = (0.0, 0.0, 0.3, 0.3, -0.1, 0.4), (0.5, 0.2, 0.1), 8.0

    def run(h):
        x = x0
        for _ in range(int(round(T / h))):
            x, _ = model.step(x, tau, NO_CURRENT, h)
        return np.array(x)

    ref = run(0.0025)
    errs = [np.max(np.abs(run(h) - ref)) for h in (0.2, 0.1, 0.05)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(3.7 < o < 4.3 for o in orders), orders


def test_linear_current_drifts_a_free_vessel_at_current_velocity():
    sim = Simulation.from_scenario("current", seed=1, control={"mode": "standby"},
                                   simulation={"coriolis": False})
    sim.run(150.0)
    beta = math.radians(45.0)
    u_c = 0.05 * math.cos(beta - sim.eta[2])
    v_c = 0.05 * math.sin(beta - sim.eta[2])
    assert sim.nu == pytest.approx([u_c, v_c, 0.0], abs=5e-5)
    p0 = sim.eta[:2].copy()
    sim.run(10.0)
    assert (sim.eta[:2] - p0) / 10.0 == pytest.approx([0.05 * math.cos(beta), 0.05 * math.sin(beta)], abs=1e-4)


def test_thesis_current_form_without_quadratic_damping_does_not_drift():
    sim = Simulation.from_scenario("current", seed=1, environment={"current": {"model": "thesis"}})
    sim.run(30.0)
    assert np.abs(sim.eta).max() == 0.0


def test_identified_quadratic_surge_damping_gives_the_hand_steady_speed():
    """With D_N on, a constant surge force T settles at d u + d_uu u² = T: u = (−d + √(d² + 4 d_uu T)) / 2 d_uu
    (X_u = −2 kg/s from Table E.1, X_|u|u = −1.32742 kg/m from Skjetne et al. 2004)."""
    model = VesselModel(V, coriolis=True, nonlinear_damping=True)
    d, duu, T = 2.0, 1.32742, 1.0
    u_hand = (-d + math.sqrt(d * d + 4 * duu * T)) / (2 * duu)
    x = (0.0,) * 6
    for _ in range(int(200 / 0.02)):
        x, _ = model.step(x, (T, 0.0, 0.0), NO_CURRENT, 0.02)
    assert x[3] == pytest.approx(u_hand, rel=1e-6)
    assert u_hand == pytest.approx(0.3959, abs=1e-4)
