"""The operator's sensor and thruster commands: validated, applied, recorded in the event log and replayed."""
from __future__ import annotations

import json

import pytest

from server.commands import CommandError, parse_command
from server.replay import replay
from server.session import Session


def test_sensor_and_thruster_commands_are_validated():
    assert parse_command("sensor", {"name": "position2", "selected": False}) == \
        {"type": "sensor", "name": "position2", "selected": False}
    assert parse_command("thruster", {"name": "bow", "enabled": True}) == {"type": "thruster", "name": "bow",
                                                                           "enabled": True}
    for kind, body, field in (("sensor", {"name": "gps", "selected": True}, "name"),
                              ("sensor", {"name": "position", "selected": 1}, "selected"),
                              ("thruster", {"name": "Stern!", "enabled": False}, "name"),
                              ("thruster", {"name": "bow"}, "enabled")):
        with pytest.raises(CommandError) as e:
            parse_command(kind, body)
        assert e.value.status == 422 and e.value.message.startswith(field), e.value.message
    # a well-formed name that is no thruster of the session's vessel: refused by the session, 409 with the names
    s = Session("x", "calm", 1)
    with pytest.raises(CommandError) as e:
        s.apply(parse_command("thruster", {"name": "stern", "enabled": False}))
    assert e.value.status == 409 and "stern" in e.value.message and "port, starboard, bow" in e.value.message
    with pytest.raises(CommandError) as e:
        s.apply(parse_command("fault", {"target": "bow_1", "mode": "trip"}))
    assert e.value.status == 409 and "not a thruster or rudder of this vessel" in e.value.message
    # the thruster faults the DP system is not told about: magnitude of a loss in (0, 1]
    assert parse_command("fault", {"target": "bow", "mode": "runaway", "magnitude": -1})["mode"] == "runaway"
    with pytest.raises(CommandError, match=r"magnitude: 999 is outside the allowed range \(0, 1\]"):
        parse_command("fault", {"target": "bow", "mode": "loss", "magnitude": 999})
    with pytest.raises(CommandError, match="is not a fault of port_rudder"):
        parse_command("fault", {"target": "port_rudder", "mode": "loss", "magnitude": 0.5})


def test_commands_are_logged_refused_when_not_fitted_and_replay_bit_for_bit():
    s = Session("x", "redundant", 3)
    script = {5: ("sensor", {"name": "position2", "selected": False}),
              20: ("thruster", {"name": "port", "enabled": False}),
              40: ("fault", {"target": "heading3", "mode": "freeze", "magnitude": 0.0}),
              60: ("fault", {"target": "starboard", "mode": "loss", "magnitude": 0.5}),
              80: ("sensor", {"name": "position2", "selected": True})}
    for k in range(150):
        if k in script:
            s.apply(parse_command(*script[k]))
        s.sim.step()
    assert [e["command"]["type"] for e in s.events[1:]] == ["sensor", "thruster", "fault", "fault", "sensor"]
    # the answer carries the capacity without the port main (still disabled at the end)
    assert s.events[2]["result"]["value"]["capacity"] == s.dp.capacity.tolist()
    # one main left: at most k_Tp ω² = 3.366 N ahead, a little less as its rudder also holds the yaw
    assert 3.3 < s.dp.capacity[0] <= 3.366
    snap = s.sim.snapshot()
    assert snap["gnc"]["thrusters"][0]["enabled"] is False
    assert snap["gnc"]["references"]["position"][1]["selected"] is True
    again = json.loads(json.dumps(replay(json.loads(json.dumps(s.events)), until_step=150).snapshot()))
    assert again == json.loads(json.dumps(snap))
    thesis = Session("y", "thesis-ch6", 1)
    with pytest.raises(CommandError) as e:
        thesis.apply(parse_command("sensor", {"name": "position3", "selected": False}))
    assert e.value.status == 409 and "not fitted" in e.value.message
    with pytest.raises(CommandError) as e:
        thesis.apply(parse_command("fault", {"target": "wind2", "mode": "jump", "magnitude": 1.0}))
    assert e.value.status == 409 and e.value.message.startswith("sensor: 'wind2' is not fitted")


def test_twin_forwards_them_to_both_runs():
    s = Session("t", "redundant", 1, twin={"a": {"allocation": "pinv"}, "b": {"allocation": "rudder"}})
    out = s.apply(parse_command("thruster", {"name": "bow", "enabled": False}))
    s.apply(parse_command("sensor", {"name": "heading2", "selected": False}))
    a, b = s.dp.a, s.dp.b
    assert a.allocator.available == b.allocator.available == (True, True, False)
    assert a.capacity.tolist() == b.capacity.tolist() == out["capacity"]
    assert a.references.heading.selected == b.references.heading.selected == [True, False, True]
