"""Environment ramps, the simulation's timeline (scheduled faults, changes, messages), the full-thrust
fault, and exercises (sim/simulation.py, sim/plant/environment/waves.py, sim/exercise.py)."""
from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from sim.config import ConfigError
from sim.exercise import Progress, exercise_catalog, load_exercise
from sim.simulation import Simulation


def _sim(scenario: str = "calm", seed: int = 1) -> Simulation:
    return Simulation.from_scenario(scenario, seed)


def test_a_ramp_is_halfway_at_half_its_time_and_at_the_target_at_its_end():
    sim = _sim()
    sim.run(1.0)
    sim.set_environment({"current": {"speed": 0.1, "direction_deg": 90.0}, "wind": {"speed": 4.0},
                         "waves": {"hs": 0.04}}, ramp_s=10.0)
    assert sim.snapshot()["environment"]["current"]["speed"] == 0.0      # no step at the command
    sim.run(5.0)
    env = sim.snapshot()["environment"]
    # calm: no current, wind or waves before; half of 0.1 m/s, 90°, 4 m/s and 0.04 m.
    assert env["current"]["speed"] == pytest.approx(0.05, abs=1e-12)
    assert env["current"]["direction"] == pytest.approx(math.radians(45.0), abs=1e-12)
    assert env["wind"]["speed"] == pytest.approx(2.0, abs=1e-12)
    assert env["waves"]["hs"] == pytest.approx(0.02, abs=1e-12)
    assert set(env["ramps"]) == {"current", "wind", "waves"}
    assert env["ramps"]["current"]["until_t"] == pytest.approx(11.0)
    sim.run(5.0)
    env = sim.snapshot()["environment"]
    assert env["current"]["speed"] == 0.1 and env["wind"]["speed"] == 4.0 and env["waves"]["hs"] == 0.04
    assert "ramps" not in env


def test_a_ramp_moves_the_value_linearly_each_step():
    sim = _sim()
    sim.set_environment({"current": {"speed": 0.1}}, ramp_s=1.0)          # 50 steps of 0.02 s
    speeds = []
    for _ in range(50):
        sim.step()
        speeds.append(sim.current.speed)
    assert np.allclose(np.diff(speeds), 0.1 / 50, atol=1e-15)
    assert speeds[-1] == 0.1


def test_a_direction_ramps_the_short_way_round():
    sim = _sim()
    sim.set_environment({"wind": {"speed": 1.0, "direction_deg": 350.0}})
    sim.set_environment({"wind": {"direction_deg": 10.0}}, ramp_s=2.0)
    sim.run(1.0)
    assert math.degrees(sim.wind.direction) % 360.0 == pytest.approx(0.0, abs=1e-9)   # via north, not via 180°


def test_a_new_ramp_starts_where_the_last_one_got_to():
    sim = _sim()
    sim.set_environment({"current": {"speed": 0.1}}, ramp_s=2.0)
    sim.run(1.0)                       # 0.05
    sim.set_environment({"current": {"speed": 0.0}}, ramp_s=1.0)
    sim.run(0.5)
    assert sim.current.speed == pytest.approx(0.025, abs=1e-12)


def test_the_sea_state_cross_fade_keeps_hs_at_the_interpolated_value():
    # Var(α S0 + β S1) = α² Hs0²/16 + β² Hs1²/16 for independent draws: 4·std = Hs(f) at every f.
    sim = _sim()
    sim.set_environment({"waves": {"hs": 0.02}})
    sim.set_environment({"waves": {"hs": 0.04}}, ramp_s=10.0)
    sim.run(5.0)
    w = sim.waves
    assert w._alpha == pytest.approx(0.5 * 0.03 / math.sqrt(0.01 ** 2 + 0.02 ** 2))
    assert w._alpha ** 2 * 0.02 ** 2 + w._beta ** 2 * 0.04 ** 2 == pytest.approx(0.03 ** 2)
    sim.run(5.0)
    assert w._next is None and w.cfg.hs == 0.04 and w._alpha == 1.0


def test_the_sea_does_not_jump_when_a_ramp_starts():
    a, b = _sim("training", 3), _sim("training", 3)
    for s in (a, b):
        s.run(2.0)
    b.set_environment({"waves": {"hs": 0.03, "tp": 1.0}}, ramp_s=20.0)
    a.step()
    b.step()
    # one step in, the target sea has weight 1/1000 of the way: the elevation is nearly the old one
    assert abs(a.waves.elevation - b.waves.elevation) < 1e-3 * 0.03


def test_a_sea_state_change_during_a_sea_state_ramp_is_refused():
    sim = _sim()
    sim.set_environment({"waves": {"hs": 0.02}}, ramp_s=10.0)
    with pytest.raises(ValueError, match="waves: a sea-state ramp is under way until t = 10 s"):
        sim.set_environment({"waves": {"hs": 0.05}}, ramp_s=5.0)
    with pytest.raises(ValueError, match="ramp_s"):
        sim.set_environment({"wind": {"speed": 1.0}}, ramp_s=float("nan"))


def _ramp_run(checkpoint_at: int | None = None) -> dict:
    sim = _sim("training", 7)
    sim.run(1.0)
    sim.set_environment({"current": {"speed": 0.08, "direction_deg": 300.0}, "wind": {"speed": 6.0},
                         "waves": {"hs": 0.03, "tp": 0.9}}, ramp_s=4.0)
    sim.schedule(3.0, "fault", {"target": "position", "mode": "jump", "magnitude": 0.2})
    for k in range(300):
        if k == checkpoint_at:
            sim = pickle.loads(pickle.dumps(sim))
        sim.step()
    return sim.snapshot()


def test_a_ramp_and_a_scheduled_fault_replay_bit_for_bit_also_through_a_checkpoint():
    first = _ramp_run()
    assert first == _ramp_run()
    assert first == _ramp_run(checkpoint_at=120)          # mid-ramp, both seas alive
    assert first["sensors"]["faults"]["position"]["mode"] == "jump"


def test_a_scheduled_fault_fires_at_its_time_not_before():
    sim = _sim()
    item = sim.schedule(1.0, "fault", {"target": "port", "mode": "trip"})
    assert item == {"at": 1.0, "kind": "fault", "target": "port", "mode": "trip", "magnitude": 0.0}
    assert sim.snapshot()["timeline"][0]["target"] == "port"
    sim.run(1.0)                     # at t = 1.0, before step 50 runs: as a command logged at step 50
    assert not sim.actuators.tripped[0] and sim.step_count == 50
    sim.step()
    assert sim.actuators.tripped[0] and sim.snapshot()["timeline"] == []


def test_timeline_items_are_checked_when_scheduled():
    sim = _sim()
    with pytest.raises(ValueError, match="mode: 'freeze' is not a fault of port"):
        sim.schedule(5.0, "fault", {"target": "port", "mode": "freeze"})
    with pytest.raises(ValueError, match="current.speed"):
        sim.schedule(5.0, "environment", {"changes": {"current": {"speed": 50.0}}})
    with pytest.raises(ValueError, match="at: "):
        sim.schedule(-1.0, "message", {"text": "x"})
    with pytest.raises(ValueError, match="text: "):
        sim.schedule(1.0, "message", {"text": ""})
    assert sim.timeline == []


def test_messages_are_kept_the_latest_twenty():
    sim = _sim()
    sim.schedule(0.0, "message", {"text": "first"})
    sim.step()
    assert sim.snapshot()["messages"] == [{"t": 0.0, "text": "first"}]
    for i in range(30):
        sim.message(f"m{i}")
    assert [m["text"] for m in sim.snapshot()["messages"]] == [f"m{i}" for i in range(10, 30)]


def test_a_thruster_failing_to_full_thrust_runs_up_to_omega_max():
    sim = _sim()
    sim.set_fault("port", "runaway")
    sim.set_actuators([0.0, 0.0, 0.0], [0.0, 0.0])
    sim.run(2.0)                     # 20 shaft time constants (0.1 s)
    a = sim.snapshot()["actuators"]["port"]
    assert a["omega"] == pytest.approx(30.0, rel=1e-8) and a["fault"] == "runaway"
    assert a["thrust"] == pytest.approx(3.74e-3 * 30.0 ** 2, rel=1e-7)     # k_Tp ω_max² (E.5) = 3.366 N
    sim.set_fault("port", "trip")                                        # the breaker opens: it stops
    sim.run(2.0)
    assert abs(sim.snapshot()["actuators"]["port"]["omega"]) < 1e-6
    with pytest.raises(ValueError, match="fault mode for bow"):
        sim.set_fault("bow", "stuck")


def test_the_shipped_exercises_load_and_schedule():
    good, bad = exercise_catalog()
    assert bad == []
    assert {"drift-off", "dgnss-jump", "gyro-freeze", "wind-squall", "drive-off"} <= set(good)
    for ex in good.values():
        sim = Simulation.from_scenario(ex.scenario, ex.seed)
        ex.schedule_into(sim)
        assert len(sim.timeline) == len(ex.timeline)


def test_a_malformed_exercise_is_refused_with_file_field_and_reason(tmp_path):
    cases = {
        "mode.toml": ('scenario = "calm"\n[[timeline]]\nt = 5\nkind = "fault"\ntarget = "port"\nmode = "freeze"\n',
                      "timeline.0.fault: Value error, mode: 'freeze' is not a fault of port"),
        "range.toml": ('scenario = "calm"\n[[timeline]]\nt = 5\nkind = "environment"\ncurrent = { speed = 9 }\n',
                       "timeline.0.environment.current.speed: Input should be less than or equal to 5"),
        "scen.toml": ('scenario = "nope"\n', "scenario: unknown scenario 'nope'"),
        "kind.toml": ('scenario = "calm"\n[[timeline]]\nt = 5\nkind = "explode"\n', "timeline.0: Input tag 'explode'"),
        "toml.toml": ('scenario = "calm"\n[[timeline\n', "malformed TOML"),
    }
    for name, (text, reason) in cases.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(ConfigError) as err:
            load_exercise(p)
        assert str(err.value).startswith(str(p)) and reason in str(err.value), str(err.value)


def test_progress_follows_the_objectives():
    ex = load_exercise("drive-off")              # radius 0.5 m, heading 15°, react within 10 s of t = 20 s
    p = Progress(ex)
    p.after_step(10.0, (0.3, 0.4, 0.0), (0.0, 0.0, 0.0), "auto_position")
    p.command(5.0)                               # before the fault: not a reaction
    rep = p.report(21.0)
    assert rep["objectives"][0]["value"] == pytest.approx(0.5) and rep["objectives"][0]["ok"]
    assert rep["objectives"][2]["ok"] is None    # still waiting, within the 10 s
    p.command(26.5)
    assert p.report(30.0)["objectives"][2] | {} == {"key": "reaction", "limit": 10.0, "value": 6.5, "ok": True,
                                                    "text": "react within 10 s of the first fault"}
    late = Progress(ex)
    assert late.report(31.0)["objectives"][2]["ok"] is False


def test_an_exercise_session_replays_bit_for_bit_from_its_log():
    from server.replay import replay
    from server.session import Session
    ex = load_exercise("wind-squall")            # a squall ramping up at t = 30 s over 10 s
    live = Session("ex", ex.scenario, ex.seed, exercise=ex.model_dump(mode="json"), trainee="Ada")
    live.apply({"type": "environment", "waves": {"hs": 0.02}, "ramp_s": 5.0})
    for _ in range(1750):                        # to t = 35 s: half-way up the squall
        live.sim.step()
    assert live.sim.environment.wind.speed == pytest.approx(5.0)       # 2 → 8 m/s, half way
    again = replay(live.events, until_step=live.sim.step_count)
    assert again.snapshot() == live.sim.snapshot()


def test_a_scheduled_sea_state_change_during_a_sea_state_ramp_ends_that_ramp_first():
    sim = _sim()
    sim.set_environment({"waves": {"hs": 0.02}}, ramp_s=10.0)
    sim.schedule(2.0, "environment", {"changes": {"waves": {"hs": 0.04}}, "ramp_s": 4.0})
    sim.run(4.0)                                 # the second ramp started at t = 2 s from hs = 0.02
    assert sim.environment.waves.hs == pytest.approx(0.03, abs=1e-12)
