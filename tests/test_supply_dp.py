"""The DP system on the full-scale supply vessel: sized by Froude similarity, no hand tuning; it holds position
in a seaway, answers the joystick and keeps holding when a thruster trips."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import Scenario, load_vessel, validate
from sim.dp.control import preset
from sim.dp.modes import DPSystem
from sim.dp.sizing import froude_ratio
from sim.simulation import Simulation

SUPPLY = load_vessel("supply")
SEA = {"current": {"speed": 0.3, "direction_deg": 150.0},
       "wind": {"speed": 8.0, "direction_deg": 200.0, "gust_std": 1.0, "gust_time": 20.0,
                "area_frontal": 300.0, "area_lateral": 800.0},
       "waves": {"hs": 1.5, "tp": 7.0, "direction_deg": 190.0, "n_components": 40}}


def run(environment: dict, mode: str = "auto_position", seed: int = 1) -> tuple[Simulation, DPSystem]:
    sc = validate(Scenario, {"name": "supply-test", "vessel": "supply",
                             "simulation": {"dt": 0.05, "control_period": 0.1},
                             "sensors": {"imu": {"rate": 20.0}, "heading": {"noise_deg": 0.1},
                                         "position": {"kind": "dgnss", "rate": 1.0, "noise": 0.3}},
                             "environment": environment, "control": {"mode": mode}}, "test")
    sim = Simulation(sc, seed=seed)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    return sim, dp


def deviations(sim: Simulation, dp: DPSystem, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    pos, head = [], []
    for k in range(int(round(seconds / sim.dt))):
        sim.step()
        if k % 10 == 0:
            sp = dp.snapshot()["setpoint"]
            pos.append(math.hypot(sim.x[0] - sp[0], sim.x[1] - sp[1]))
            head.append(math.degrees(abs((float(dp.estimate.eta[2]) - sp[2] + math.pi) % (2 * math.pi) - math.pi)))
    return np.array(pos), np.array(head)


def test_sized_by_froude_similarity_from_cybership_ii():
    sim, dp = run({})
    k = froude_ratio(SUPPLY)
    assert k == pytest.approx(82.8 / 1.255)                                     # 66.0
    c = dp.controller.gains
    assert c.omega_x == pytest.approx(preset("default").omega_x / math.sqrt(k))  # 0.8 rad/s -> 0.098 rad/s
    assert c.kibar_y == pytest.approx(preset("default").kibar_y * k ** -1.5)
    r = dp.reference.gains
    assert r.v_max_x == pytest.approx(0.10 * math.sqrt(k))                      # 0.81 m/s
    # accelerations: Froude keeps 0.05 m/s², the capacity caps it at half of X_max / m11
    assert r.a_max_x == pytest.approx(min(0.05, 0.5 * dp.capacity[0] / dp.M[0, 0]))
    assert dp.rot.gains.rot_limit_deg == pytest.approx(10.0 / math.sqrt(k))    # 1.2°/s at full yaw
    assert dp.observer.gains.gate_position == pytest.approx(0.25 * k)           # 16.5 m
    # capacity from the layout: surge ≥ the two mains astern, 2·34240·2.55² = 445 kN
    assert dp.capacity[0] >= 2 * 34240.0 * 2.55 ** 2 * 0.99


def test_holds_position_in_a_seaway_without_hand_tuning():
    sim, dp = run(SEA)
    pos, head = deviations(sim, dp, 180.0)
    assert dp.mode == "auto_position" and not dp.alarms
    pos, head = pos[len(pos) // 4:], head[len(head) // 4:]
    assert np.percentile(pos, 95) < 3.0 and np.percentile(head, 95) < 2.0


def test_joystick_sway_moves_her_sideways_holding_heading():
    sim, dp = run({}, mode="standby")
    sim.run(30.0)                                             # the observer settled, as an operator would wait
    assert dp.request_mode("joystick_heading")[0]
    dp.set_joystick(0.0, 1.0, 0.0)
    sim.run(90.0)
    psi, u, v = sim.x[2], sim.x[3], sim.x[4]
    # full stick is the pure-sway capacity with no moment left over: about 0.43 MN (tunnels, azimuth, one
    # rudder's lift aft), not the sum of the lateral thrusts
    assert dp.capacity[1] == pytest.approx(428e3, rel=0.05)
    assert v > 1.0 and abs(u) < 0.1 * v                       # to starboard, mostly sideways
    assert abs(math.degrees(psi)) < 2.0                       # Auto heading holds her heading meanwhile
    assert sim.snapshot()["actuators"]["bow_1"]["omega"] > 1.0             # the bow tunnels push


def test_a_tripped_bow_tunnel_leaves_the_allocation_and_she_holds():
    sim, dp = run(SEA)
    sim.run(30.0)
    sim.set_fault("bow_1", "trip")
    pos, _ = deviations(sim, dp, 90.0)
    assert "bow_1 thruster tripped: out of the allocation" in dp.alarms
    assert sim.snapshot()["actuators"]["bow_1"]["omega"] == pytest.approx(0.0, abs=0.05)
    assert dp.allocator.available[2] is False and pos.max() < 3.0
