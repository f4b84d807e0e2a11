"""Actuator forward model (E.5)-(E.8), (7.5) against hand-derivable numbers
(docs/theory/vessel-and-environment.md §2.2)."""
import math

import pytest

from sim.config import load_vessel
from sim.plant.actuators import ActuatorDynamics, actuator_forces, shaft_power, thrust, unit_forces

V = load_vessel("cybership2")


def test_thrust_coefficients_give_published_kt():
    # K_T = k / (ρ d⁴) with ω in rev/s (D.55): 0.288 ahead, 0.390 astern.
    d4 = V.rho * V.actuators.main.diameter ** 4
    assert V.actuators.main.k_tp / d4 == pytest.approx(0.2886, abs=1e-4)
    assert V.actuators.main.k_tn / d4 == pytest.approx(0.3897, abs=1e-4)


def test_thrust_branches():
    assert thrust(10.0, 3.74e-3, 5.05e-3) == pytest.approx(0.374)
    assert thrust(-10.0, 3.74e-3, 5.05e-3) == pytest.approx(-0.505)
    assert thrust(0.0, 1.0, 2.0) == 0.0


def test_rudder_sample_point_by_hand():
    # (E.5)-(E.8) at (ω, δ) = (20, 0.5): F = (1.1512, 0.6888) N.
    f = unit_forces(V, [20.0, 0.0, 0.0], [0.5, 0.0])
    assert f[0] == pytest.approx([1.1512, 0.6888], abs=1e-4)
    assert f[1] == pytest.approx([0.0, 0.0])


def test_velocity_corrections_in_thrust():
    # (D.69)-(D.70): ΔL = 1 + 0.343 √T, ΔD = 1 + 0.158 √T.
    r = V.actuators.rudder
    assert r.k_lw / math.sqrt(V.actuators.main.k_tp) == pytest.approx(0.3434, abs=1e-4)
    assert r.k_dw / math.sqrt(V.actuators.main.k_tp) == pytest.approx(0.1576, abs=1e-4)


def test_no_rudder_force_astern():
    f = unit_forces(V, [-15.0, -15.0, 0.0], [0.5, -0.5])
    assert f[0, 1] == 0.0 and f[1, 1] == 0.0
    assert f[0, 0] == pytest.approx(-5.05e-3 * 225)


def test_generalised_force_moment_arms():
    # Bow thrust alone: Y = T3, N = x3 T3 (7.5).
    tau = actuator_forces(V, [0.0, 0.0, 30.0], [0.0, 0.0])
    t3 = 1.84e-4 * 900
    assert tau == pytest.approx([0.0, t3, 0.466 * t3])
    # Equal mains ahead give no yaw; differential gives N = -l_y F_x summed.
    tau = actuator_forces(V, [10.0, -10.0, 0.0], [0.0, 0.0])
    assert tau[2] == pytest.approx(0.075 * 0.374 + 0.075 * 0.505)


def test_power_scales_with_cube():
    p = shaft_power(V, [10.0, 20.0, -5.0])
    assert p[1] / p[0] == pytest.approx(8.0)
    assert p[2] > 0


def test_shaft_lag_and_rudder_rate_limit():
    dyn = ActuatorDynamics(V, dt=0.02)
    dyn.command([10.0, 100.0, -100.0], [1.0, -0.1])
    dyn.step()
    tc = V.actuators.main.time_constant
    assert dyn.state.omega[0] == pytest.approx(10.0 * (1 - math.exp(-0.02 / tc)))
    assert dyn.state.omega_cmd[1] == V.actuators.main.omega_max        # clamped command
    assert dyn.state.omega_cmd[2] == -V.actuators.bow.omega_max
    step = math.radians(V.actuators.rudder.rate_max_deg) * 0.02
    assert dyn.state.delta == pytest.approx([step, -step])
    ideal = ActuatorDynamics(V, dt=0.02, ideal=True)
    ideal.command([10.0, 0.0, 0.0], [0.3, 0.0])
    ideal.step()
    assert ideal.state.omega[0] == 10.0 and ideal.state.delta[0] == 0.3
