"""DPSystem: modes, bumpless transfer, refusals and closed-loop behaviour (sim/dp/modes.py)."""
import json
import math

import numpy as np
import pytest

from sim.dp.modes import MODES, DPSystem
from sim.plant.actuators import actuator_forces
from sim.simulation import Simulation

QUIET = {"sensors": {"position": {"noise": 0.0}, "heading": {"noise_deg": 0.0},
                     "imu": {"accel_noise": 0.0, "gyro_noise": 0.0}}}


def run(scenario, seconds, events=(), seed=2, transfer_time=None, **over):
    sim = Simulation.from_scenario(scenario, seed=seed, **over)
    dp = DPSystem(sim.vessel, sim.scenario) if transfer_time is None else \
        DPSystem(sim.vessel, sim.scenario, transfer_time=transfer_time)
    sim.gnc = dp
    ev = sorted(events, key=lambda e: e[0])
    rows, marks = [], []
    for k in range(int(round(seconds / sim.control_period))):
        while ev and ev[0][0] <= sim.t + 1e-9:
            out = ev.pop(0)[1](sim, dp)
            marks.append((k, out))
        for _ in range(sim.control_every):
            sim.step()
        rows.append((sim.t, *sim.eta, *dp.tau_cmd, *dp.reference.outputs()[0]))
    return sim, dp, np.array(rows), marks


def mode(m):
    return lambda s, d: d.request_mode(m)


def test_holds_position_in_current_without_steady_state_error():
    sim, dp, a, _ = run("current", 300.0)
    assert dp.mode == "auto_position"
    late = a[:, 0] > 150
    assert np.all(np.abs(a[late, 1:3].mean(0)) < 1.5e-3)       # m; noise-driven std ≈ 3 mm
    assert abs(a[late, 3].mean()) < math.radians(0.05)
    # the thrust balances the current load (it points with the flow, North-East)
    assert a[late, 4].mean() < -0.03 and a[late, 5].mean() < -0.1


@pytest.mark.parametrize("axis,step", [("sway", 0.3), ("heading", math.radians(10))])
def test_setpoint_steps_settle_without_overshoot_beyond_the_reference(axis, step):
    sp = (0.0, step, 0.0) if axis == "sway" else (0.0, 0.0, step)
    ev = [(5.0, mode("auto_position")), (10.0, lambda s, d: d.set_setpoint(*sp))]
    sim, dp, a, _ = run("calm", 110.0, events=ev, **QUIET)
    j = 2 if axis == "sway" else 3
    ref = a[:, 6 + j]
    assert ref.max() <= step + 1e-9                               # the reference itself never overshoots
    over = a[:, j].max() - step
    tol = 1e-3 if axis == "sway" else math.radians(0.05)
    assert over < tol, over
    assert abs(a[-1, j] - step) < tol                             # settled
    assert np.abs(a[a[:, 0] > 10, j] - ref[a[:, 0] > 10]).max() < 0.1 * step   # tracks the smooth reference


def test_wave_filter_cuts_the_wave_frequency_thrust():
    """thesis-ch6, PID preset: τ content in [0.5, 3]·ω_p with the wave filter on vs off."""
    w0 = 2 * math.pi / 0.75

    def wf_content(on):
        ev = [(0.0, lambda s, d: d.set_gains("observer", {"wave_filter": on}))]
        sim, dp, a, _ = run("thesis-ch6", 90.0, events=ev, control={"controller_preset": "pid"})
        x = a[a[:, 0] > 30, 4:6]
        X = np.fft.rfft(x - x.mean(0), axis=0)
        w = 2 * math.pi * np.fft.rfftfreq(len(x), sim.control_period)
        sel = (w >= 0.5 * w0) & (w <= 3 * w0)
        return np.sum(np.abs(X[sel]) ** 2)
    ratio = wf_content(False) / wf_content(True)
    print(f"WF thrust content off/on = {ratio:.1f}")
    assert ratio > 10.0


def test_mode_changes_in_any_order_never_jump_the_thrust_command():
    """Random sequence of modes (seeded), joystick held off-centre, setpoint moves: the largest τ
    change at a switch is no larger than what normal reference-model driven operation produces."""
    rng = np.random.default_rng(7)
    seq = list(rng.choice(MODES, size=14))
    ev = [(2.0, lambda s, d: d.set_joystick(0.15, -0.2, 0.1))]
    t = 8.0
    for m in seq:
        ev.append((t, mode(str(m))))
        t += float(rng.uniform(6.0, 12.0))
    ev.append((40.0, lambda s, d: d.set_setpoint(0.5, -0.3, math.radians(20))))
    sim, dp, a, marks = run("training", t + 10.0, events=ev, seed=4)
    tau = a[:, 4:7]
    dtau = np.abs(np.diff(tau, axis=0))
    switch = np.zeros(len(dtau), dtype=bool)
    for k, out in marks[1:]:
        if isinstance(out, tuple) and out[0]:
            switch[max(k - 1, 0):k + 3] = True
    assert switch.sum() >= 10
    normal = dtau[~switch].max(axis=0)
    at_switch = dtau[switch].max(axis=0)
    cap = dp.capacity
    assert np.all(at_switch <= 1.5 * normal + 1e-3), (at_switch, normal)
    assert np.all(at_switch < 0.05 * cap), (at_switch, cap)


def test_without_transfer_blending_the_same_change_does_jump():
    """The check above can fail: DP → joystick (stick centred) without blending drops the DP force."""
    ev = [(5.0, mode("auto_position")), (60.0, mode("joystick"))]
    sim, dp, a, marks = run("current", 62.0, events=ev, transfer_time=0.0)
    k = marks[1][0]
    jump = np.abs(a[k, 4:7] - a[k - 1, 4:7]).max()
    assert jump > 0.1


def test_dp_entry_takes_over_the_joystick_force():
    ev = [(1.0, lambda s, d: d.set_joystick(0.0, 0.3, 0.0)), (1.0, mode("joystick")),
          (20.0, mode("auto_position")),
          (20.08, lambda s, d: (d.tau_ctrl.copy(), d._blend_value().copy()))]
    sim, dp, a, marks = run("calm", 25.0, events=ev)
    k = marks[2][0]
    assert a[k - 1, 5] == pytest.approx(0.3 * dp.capacity[1], rel=1e-6)
    assert a[k, 5] == pytest.approx(a[k - 1, 5], abs=0.02)        # sway force carried over...
    tau_ctrl, blend = marks[3][1]
    assert tau_ctrl[1] == pytest.approx(a[k - 1, 5], abs=0.02)    # ...by the controller itself
    # (reference starts at ν̂, τ_rff = D ν_d; what is left is the reference's braking towards the
    # stopping point, 2 % of the force)
    assert np.abs(blend).max() < 0.02


@pytest.mark.parametrize("target", ["joystick_heading", "auto_heading", "auto_position"])
def test_entered_at_rest_the_setpoint_is_where_she_is(target):
    # nearly at rest (|r̂| ~ 1e-4 rad/s) the vessel stops while the braking still ramps in; the stopping point
    # once went negative there and put the heading setpoint 24° away, so Auto heading turned her
    sim, dp, _, _ = run("calm", 5.2, events=[(0.0, mode("joystick")), (5.0, mode(target))])
    sp, est = np.array(dp.snapshot()["setpoint"]), dp.estimate.eta
    assert abs(math.degrees(sp[2] - est[2])) < 0.2
    if target == "auto_position":
        assert math.hypot(sp[0] - est[0], sp[1] - est[1]) < 0.01


def test_refused_transitions_say_why():
    sim = Simulation.from_scenario("calm", seed=1)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    ok, why = dp.request_mode("auto_position")
    assert not ok and "observer not initialised" in why
    ok, why = dp.request_mode("hover")
    assert not ok and "unknown mode" in why
    sim.run(2.0)
    sim.set_fault("position", "dropout")
    sim.run(1.0)
    ok, why = dp.request_mode("auto_position")
    assert not ok and "no valid position reference" in why
    ok, _ = dp.request_mode("auto_heading")                       # heading still available
    assert ok and dp.mode == "auto_heading"
    sim.set_fault("heading", "dropout")
    sim.run(1.0)
    ok, why = dp.request_mode("joystick_heading")
    assert not ok and "heading" in why
    assert dp.request_mode("joystick") == (True, "")


def test_standby_passes_direct_setpoints_and_validates_them():
    sim = Simulation.from_scenario("calm", seed=1)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    dp.set_direct([10.0, 10.0, 0.0], [0.1, 0.1])
    sim.run(1.0)
    cmd = sim.last_command
    assert np.allclose(cmd.omega, [10, 10, 0]) and np.allclose(cmd.delta, [0.1, 0.1])
    assert np.allclose(cmd.tau, actuator_forces(sim.vessel, cmd.omega, cmd.delta))
    with pytest.raises(ValueError, match="omega"):
        dp.set_direct([100.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="joystick"):
        dp.set_joystick(1.5, 0.0, 0.0)


def test_gain_api_is_json_and_names_fields_and_ranges():
    sim = Simulation.from_scenario("calm", seed=1)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    sim.run(1.0)
    schema = dp.gain_schema()
    om = schema["controller"]["properties"]["omega_x"]
    assert om["minimum"] == 0.05 and om["maximum"] == 3.0 and om["unit"] == "rad/s" and om["default"] == 1.2
    json.dumps({"g": dp.gains(), "s": schema, "p": dp.presets(), "snap": sim.snapshot()})
    assert set(dp.presets()) >= {"pid", "low", "high", "ch7", "default"}
    out = dp.set_gains("controller", {"preset": "high"})
    assert out["gamma_x"] == 2.0
    with pytest.raises(ValueError, match=r"delta.*allowed range \[1, 100\]"):
        dp.set_gains("observer", {"delta": 0.2})
    with pytest.raises(ValueError, match="gain group"):
        dp.set_gains("thrusters", {})
    v0 = dp.snapshot()["gains_version"]
    dp.set_gains("reference", {"omega_x": 0.2})
    assert dp.snapshot()["gains_version"] == v0 + 1
    dp.set_allocator("pinv")
    assert dp.gains()["allocation"]["method"] == "pinv"


def test_ch7_scenario_sway_step_with_the_position_only_observer():
    sim, dp, a, _ = run("thesis-ch7-sway-step", 40.0)
    assert dp.observer_kind == "position_only" and dp.mode == "auto_position"
    assert dp.reference.bypass
    assert 0.05 < a[-1, 2] < 0.31 and np.all(np.isfinite(a))
