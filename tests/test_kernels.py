"""The compiled kernels (sim/kernels): hand-derivable numbers, pickling of the state they work on,
and a session that starts in under 1 s in a fresh worker process once the kernels are loaded."""
import importlib.util
import math
import pickle
from pathlib import Path

import numpy as np

from sim.config import load_vessel
from sim.kernels import actuators as ka
from sim.kernels import allocation as kal
from sim.kernels import control as kc
from sim.kernels import vessel as kv
from sim.plant.actuators import forward_coefficients
from sim.plant.vessel import VesselModel

ROOT = Path(__file__).resolve().parents[1]
V = load_vessel("cybership2")


def test_two_mains_ahead_give_pure_surge():
    # ω = 10 rev/s on both mains, δ = 0: T = k_Tp ω² each, τ = [2T, 0, −l_y1 T − l_y2 T = 0] (E.5), (7.5)
    c = forward_coefficients(V)
    xy = np.array([V.actuators.port_xy, V.actuators.starboard_xy, (V.actuators.bow_x, 0.0)])
    tau = ka.generalised_force(np.array([10.0, 10.0, 0.0]), np.zeros(2), c, xy)
    t = V.actuators.main.k_tp * 100.0
    assert abs(tau[0] - 2 * t) < 1e-15 and tau[1] == 0.0 and abs(tau[2]) < 1e-15


def test_bow_thruster_moment_arm():
    c = forward_coefficients(V)
    xy = np.array([V.actuators.port_xy, V.actuators.starboard_xy, (V.actuators.bow_x, 0.0)])
    tau = ka.generalised_force(np.array([0.0, 0.0, 5.0]), np.zeros(2), c, xy)
    f = V.actuators.bow.k_tp * 25.0
    assert abs(tau[1] - f) < 1e-15 and abs(tau[2] - V.actuators.bow_x * f) < 1e-15


def test_vessel_at_rest_accelerates_as_m_inverse_tau():
    # at rest with no current every velocity-dependent term vanishes: ν̇ = M⁻¹ τ (2.63)
    m = VesselModel(V, coriolis=True, nonlinear_damping=True)
    tau = np.array([1.0, -0.5, 0.2])
    nd = kv.nu_dot(np.zeros(6), tau, np.zeros(2), m.Minv, m.D, m.p, m.flags)
    assert np.allclose(nd, np.linalg.solve(m.M, tau), rtol=1e-14, atol=0)


def test_rk4_matches_the_exact_surge_decay():
    # surge alone, linear damping: u(t) = u0 e^{−d t / m}; RK4 error at h = 0.02 s is O(h⁵) per step
    m = VesselModel(V, coriolis=False, nonlinear_damping=False)
    x = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0])
    for _ in range(100):
        x, _, _ = kv.rk4(x, np.zeros(3), np.zeros(2), 0.02, m.Minv, m.D, m.p, m.flags)
    exact = 0.3 * math.exp(-m.D[0, 0] / m.M[0, 0] * 2.0)
    assert abs(x[3] - exact) < 1e-10 and x[4] == 0.0


def test_control_law_is_proportional_at_rest():
    # η̂ = 0 (ψ = 0), η_d = −e, ν̂ = ν_d = 0, ξ = 0, a_f = 0: τ = −K_p η_e with η_e = e
    Kp = np.diag([2.0, 3.0, 4.0])
    z3, z2 = np.zeros(3), np.zeros(2)
    e = np.array([0.1, -0.2, 0.05])
    tau, eta_e, _ = kc.control_law(z3, z3, z3, -e, z3, z3, z3, z2, Kp, np.eye(3), np.zeros((3, 3)),
                                   np.zeros((3, 2)), np.eye(3), np.eye(3))
    assert np.allclose(eta_e, e, rtol=0, atol=1e-15) and np.allclose(tau, -Kp @ eta_e, rtol=1e-15, atol=0)


def test_wrap_convention():
    # [−π, π), bit for bit the convention of sim/frames.py
    from sim.frames import wrap
    for a in (math.pi, -math.pi, 0.5, 7.0, -7.0, 1e-300):
        assert kc.wrap(a) == wrap(a)
    assert kc.wrap(math.pi) == -math.pi


def test_inverse_map_round_trip():
    from sim.dp.allocation.inverse import ActuatorModel
    m = ActuatorModel.of(V)
    fx, fy = kal.main_forces(m.params, 12.0, 0.3)
    w, d, sat = kal.inverse_main(m.params, fx, fy, 0, 1e-12, 8)
    assert not sat and abs(w - 12.0) < 1e-9 and abs(d - 0.3) < 1e-9


def test_simulation_state_pickles_with_its_kernels():
    from sim.dp.modes import DPSystem
    from sim.simulation import Simulation
    sim = Simulation.from_scenario("training", seed=4, control={"mode": "auto_position"})
    sim.gnc = DPSystem(sim.vessel, sim.scenario)
    sim.run(1.0)
    copy = pickle.loads(pickle.dumps(sim))
    sim.run(1.0)
    copy.run(1.0)
    assert np.array_equal(sim.x, copy.x) and np.array_equal(sim.gnc.observer.x, copy.gnc.observer.x)


def test_session_starts_within_1_s_in_a_fresh_process():
    spec = importlib.util.spec_from_file_location("session_start", ROOT / "bench" / "session_start.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    best = min(mod.measure()["session_s"] for _ in range(2))   # best of two: the machine is shared
    assert best < 1.0, f"session creation took {best:.2f} s after the kernels were loaded"
