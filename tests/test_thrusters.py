"""Thrusters in and out of the allocation (tripped, or disabled by the operator), the capacity that follows,
and the failures found from the feedback (sim/dp/thrusters.py, docs/theory/allocation.md §9)."""
import math

import numpy as np
import pytest

from sim.config import load_vessel
from sim.dp.allocation import make_allocator
from sim.dp.modes import DPSystem, axis_capacity
from sim.dp.thrusters import PERSIST, ThrusterMonitor
from sim.simulation import Simulation

V = load_vessel("cybership2")
A = V.actuators
W2 = A.main.omega_max ** 2          # 900 (rev/s)²


def dp_sim(scenario="current", method=None, **overrides):
    sim = Simulation.from_scenario(scenario, seed=1, **overrides)
    dp = DPSystem(sim.vessel, sim.scenario)
    if method:
        dp.set_allocator(method)
    sim.gnc = dp
    return sim, dp


def test_capacity_after_a_bow_trip_is_the_hand_computed_sum():
    """Pseudo-inverse, bow out: surge = the two mains ahead (the smaller direction), 2 k_Tp ω²; yaw = one main
    ahead and one astern at the lever |l_y|: |l_y| (k_Tp + k_Tn) ω²; no sway left."""
    alloc = make_allocator("pinv", V)
    alloc.set_available((True, True, False))
    cap = axis_capacity(alloc)
    ly = abs(A.port_xy[1])
    assert cap[0] == pytest.approx(2 * A.main.k_tp * W2, rel=1e-9)                      # 6.732 N
    assert cap[2] == pytest.approx(ly * (A.main.k_tp + A.main.k_tn) * W2, rel=1e-9)      # 0.593 N m
    assert cap[1] <= 1e-6
    # and in closed loop: the trip reaches the frame's gnc.capacity at the next control period
    sim, dp = dp_sim(method="pinv")
    sim.run(1.0)
    sim.set_fault("bow", "trip")
    sim.run(2 * sim.control_period)
    assert dp.snapshot()["capacity"] == pytest.approx(cap.tolist())
    assert sim.snapshot()["gnc"]["thrusters"][2] == {"name": "bow", "enabled": True, "ready": False,
                                                      "available": False, "fault": None, "detail": None}


@pytest.mark.parametrize("method", ["pinv", "qp", "rudder"])
@pytest.mark.parametrize("thruster", [0, 1, 2])
def test_a_tripped_thruster_leaves_the_allocation_within_one_control_period(method, thruster):
    sim, dp = dp_sim(method=method)
    sim.run(20.0)
    while sim.step_count % sim.control_every:        # at a control instant
        sim.step()
    assert abs(dp.last_command.omega[thruster]) > 0.5
    sim.set_fault(("port", "starboard", "bow")[thruster], "trip")
    sim.step()                                        # the next control update ran here
    assert dp.allocator.available[thruster] is False
    assert dp.last_command.omega[thruster] == 0.0
    if thruster < 2:
        assert dp.last_command.delta[thruster] == 0.0 and dp.allocator.last_forces[2 * thruster + 1] == 0.0
    assert np.all(dp.capacity <= axis_capacity(make_allocator(method, V)) + 1e-9)
    assert f"{('port', 'starboard', 'bow')[thruster]} thruster tripped: out of the allocation" in dp.alarms


@pytest.mark.parametrize("method", ["qp", "rudder"])
def test_what_is_left_gives_an_attainable_tau_exactly(method):
    """Port out: the starboard unit and the bow still give small demands exactly (three forces for three axes;
    these need the starboard rudder's lift to starboard, inside its inward sector)."""
    alloc = make_allocator(method, V)
    alloc.set_available((False, True, True))
    for tau in ([0.3, 0.05, 0.0], [0.2, 0.1, 0.02]):
        cmd = alloc.allocate(np.array(tau))
        assert cmd.omega[0] == 0.0 and cmd.delta[0] == 0.0
        assert cmd.tau == pytest.approx(tau, abs=1e-6)


def test_main_propeller_trip_in_current_holds_when_the_rest_suffices():
    """Current from ahead: the starboard main pushes ahead and its rudder, with the bow, keeps the heading."""
    sim, dp = dp_sim(environment={"current": {"direction_deg": 180.0}})
    sim.run(40.0)
    sim.set_fault("port", "trip")
    worst = 0.0
    for _ in range(int(60.0 / sim.dt)):
        sim.step()
        worst = max(worst, math.hypot(sim.x[0], sim.x[1]))
    assert dp.mode == "auto_position"
    assert worst < 0.05 and abs(math.degrees(sim.x[2])) < 2.0
    assert dp.alarms == ["port thruster tripped: out of the allocation"]


def test_bow_trip_in_a_beam_current_drifts_off_with_an_alarm():
    """Pseudo-inverse (rudders at zero) without the bow has no sway force: the beam current takes the vessel."""
    sim, dp = dp_sim(method="pinv", environment={"current": {"direction_deg": 90.0}})
    sim.run(40.0)
    sim.set_fault("bow", "trip")
    sim.run(60.0)
    assert math.hypot(sim.x[0], sim.x[1]) > 1.0
    assert "bow thruster tripped: out of the allocation" in dp.alarms
    assert any(a.startswith("DP demand beyond the thrust capacity") and "sway no thrust left" in a for a in dp.alarms)


def test_operator_disables_and_enables_a_thruster():
    sim, dp = dp_sim(method="pinv")
    full = dp.capacity.copy()
    out = dp.set_thruster("bow", False)
    assert out["capacity"][1] <= 1e-6 and dp.allocator.available == (True, True, False)
    sim.run(1.0)
    assert dp.last_command.omega[2] == 0.0
    assert "bow thruster disabled for DP by the operator" in dp.alarms
    dp.set_thruster("bow", True)
    assert dp.capacity.tolist() == full.tolist()
    with pytest.raises(ValueError, match="allowed: port, starboard, bow"):
        dp.set_thruster("stern", False)


def _monitor(fb_of, seconds, omega=(10.0, 10.0, 20.0), delta=(0.0, 0.0)):
    """Constant command; the monitor's expectation settles to it (lag 0.1 s), the feedback is fb_of(expected)."""
    m = ThrusterMonitor(V)
    h = 0.04
    for _ in range(int(round(seconds / h))):
        m.update(*fb_of(m), (True, True, True), h)
        m.commanded(omega, delta)
    return m


def test_thrust_loss_found_with_its_share():
    """Thrust ∝ ω² (E.5): a shaft at √0.4 of its speed gives 40 % of the thrust, a 60 % loss."""
    m = _monitor(lambda m: ((m._w[0], m._w[1] * math.sqrt(0.4), m._w[2]), tuple(m._d)), 3.0)
    assert m.faults[0] is None and m.faults[2] is None
    assert m.faults[1] == "starboard thruster short of its command: thrust loss"
    assert m.details[1].endswith("about 60 %")


def test_runaway_and_stuck_rudder_found():
    m = _monitor(lambda m: ((m._w[0], m._w[1], 60.0), (m._d[0], 0.0)), 3.0, delta=(0.3, 0.3))
    assert "bow thruster at full thrust ahead against its command" in m.faults[2] and "runaway" in m.faults[2]
    assert m.rudder_faults[0] is None
    assert m.rudder_faults[1] == "starboard rudder not following its command: stuck rudder"
    assert m.rudder_details[1] == "at 0.0° for 17.2°"          # 0.3 rad


def test_a_mismatch_shorter_than_persist_raises_nothing():
    m = _monitor(lambda m: ((m._w[0], m._w[1], 60.0), tuple(m._d)), PERSIST - 0.1)
    assert m.alarms == []


@pytest.mark.parametrize("target,mode,magnitude,text,sway", [
    ("starboard", "loss", 0.6, "starboard thruster short of its command", 0.5),
    ("bow", "runaway", 1.0, "bow thruster at full thrust ahead", 0.5),
    ("port_rudder", "stuck", 0.0, "port rudder not following its command", -0.5),   # port lifts to port
])
def test_failures_the_dp_system_is_not_told_about_raise_alarms_with_their_cause(target, mode, magnitude, text, sway):
    sim, dp = dp_sim("training")
    dp.request_mode("joystick")
    sim.run(20.0)
    assert not any("command" in a for a in dp.alarms)
    sim.set_fault(target, mode, magnitude)
    dp.set_joystick(0.3, sway, 0.0)            # asks every actuator to move
    sim.run(5.0)
    assert any(a.startswith(text) for a in dp.alarms), dp.alarms
    assert not any("tripped" in a for a in dp.alarms)


def test_no_false_thruster_alarms_in_normal_operation():
    sim, dp = dp_sim("training")
    dp.request_mode("joystick")
    seen = set()
    for joy in ((0.5, 0.0, 0.0), (-0.5, 0.8, 0.3), (0.0, -1.0, -1.0), (0.0, 0.0, 0.0)):
        dp.set_joystick(*joy)
        for _ in range(int(15.0 / sim.dt)):
            sim.step()
            seen.update(a for a in dp.thrusters.alarms)
    assert seen == set()
