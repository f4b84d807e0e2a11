"""The full-scale supply vessel in the simulation loop: the 6-DOF unified plant behind the 3-DOF interface,
its thrusters, the current through the relative damping, and the wave loads from its data."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import Scenario, load_vessel, validate
from sim.simulation import Simulation

SUPPLY = load_vessel("supply")
D = {"surge": 1.44170e5}          # B_v11(0) of the vessel file [kg/s]


def scenario(**environment) -> Scenario:
    return validate(Scenario, {"name": "supply-test", "vessel": "supply",
                               "simulation": {"dt": 0.05, "control_period": 0.1},
                               "sensors": {"imu": {"rate": 20.0}}, "environment": environment}, "test")


def test_steady_surge_speed_is_thrust_over_damping():
    sim = Simulation(scenario(), seed=1)
    n = SUPPLY.thrusters[0].omega_max
    sim.set_actuators([n, n, 0.0, 0.0, 0.0], [0.0, 0.0], [0.0])
    sim.run(400.0)                                  # > 8 surge time constants M11/D11 = 7.01e6/1.44e5 = 48.6 s
    X = 2 * 47940.0 * n ** 2                         # k_Tp n² (E.5), no rudder drag at δ = 0
    u = sim.x[3]
    assert u == pytest.approx(X / D["surge"], rel=0.01)            # 4.32 m/s: the fluid memory has no DC gain
    assert abs(sim.x[4]) < 1e-6 and abs(sim.x[5]) < 1e-8          # symmetric: no sway, no yaw
    assert sim.tau_thr[0] == pytest.approx(X, rel=1e-12)
    # the thrust 4.5 m below the waterline trims her by the head: M = z_t X against the pitch stiffness
    assert sim.attitude.pitch > 0.0
    snap = sim.snapshot()
    assert list(snap["actuators"]) == ["port_main", "stbd_main", "bow_1", "bow_2", "azimuth"]
    assert snap["actuators"]["azimuth"]["alpha"] == 0.0 and "delta" in snap["actuators"]["port_main"]
    assert snap["energy"]["port_main"] > 0.0 and snap["energy"]["bow_1"] == 0.0


def test_a_current_carries_her_at_its_speed():
    sim = Simulation(scenario(current={"speed": 0.5, "direction_deg": 90.0}), seed=1)
    sim.run(600.0)           # 6 sway time constants (M22/D22 = 93 s; the fluid memory adds to the lag)
    # τ_c = D ν_c, the memory on ν − ν_c: at rest against the water she ends up moving with it, to the east
    psi, u, v = sim.x[2], sim.x[3], sim.x[4]
    north, east = math.cos(psi) * u - math.sin(psi) * v, math.sin(psi) * u + math.cos(psi) * v
    assert east == pytest.approx(0.5, rel=0.01) and abs(north) < 0.005
    assert sim.x[1] > 200.0


def test_the_sea_is_the_wave_data_sea_and_moves_the_hull():
    sim = Simulation(scenario(waves={"hs": 2.5, "tp": 8.0, "direction_deg": 90.0, "n_components": 60}), seed=3)
    z, roll = [], []
    for k in range(6000):                            # 300 s
        sim.step()
        z.append(sim.waves.elevation)
        roll.append(sim.attitude.roll)
        if k == 1199:
            at_60 = sim.x
    assert 4 * np.std(z) == pytest.approx(2.5, rel=0.15)
    assert np.std(roll) > math.radians(0.3)          # beam sea: she rolls
    # deterministic: the same seed, the same run
    again = Simulation(scenario(waves={"hs": 2.5, "tp": 8.0, "direction_deg": 90.0, "n_components": 60}), seed=3)
    again.run(60.0)
    assert again.x == at_60


def test_sea_states_outside_the_data_or_the_scale_are_refused():
    with pytest.raises(ValueError, match=r"waves\.tp: 0\.75 s is outside the allowed range"):
        Simulation(scenario(waves={"hs": 1.0, "tp": 0.75}), seed=1)
    sim = Simulation(scenario(), seed=1)
    with pytest.raises(ValueError, match=r"waves\.tp: 0\.5 s is outside"):
        sim.set_environment({"waves": {"hs": 1.0, "tp": 0.5}})
    assert sim.environment.waves.hs == 0.0                       # nothing applied
    with pytest.raises(ValueError, match=r"waves\.hs: .*allowed range \[0, 16\] m"):
        sim.set_environment({"waves": {"hs": 17.0, "tp": 12.0}})


def test_layout_faults_by_thruster_name():
    sim = Simulation(scenario(), seed=1)
    n = [t.omega_max for t in SUPPLY.thrusters]
    sim.set_actuators(n, [0.0, 0.0], [0.0])
    sim.set_fault("bow_2", "trip")
    sim.set_fault("stbd_main_rudder", "stuck")
    sim.run(20.0)
    snap = sim.snapshot()["actuators"]
    assert snap["bow_2"]["tripped"] and snap["bow_2"]["omega"] == 0.0 and snap["bow_1"]["omega"] > 3.9
    assert snap["stbd_main"]["rudder_stuck"] and not snap["port_main"]["rudder_stuck"]
    with pytest.raises(ValueError, match="fault mode for bow_1"):
        sim.set_fault("bow_1", "stuck")
    with pytest.raises(ValueError, match="not a thruster or rudder of this vessel .*port_main, stbd_main, bow_1"):
        sim.schedule(30.0, "fault", {"target": "port", "mode": "trip"})
