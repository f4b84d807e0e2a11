"""The instructor station's API against the real server: roles (take and hand back control, refusals),
messages, scheduled faults and ramps over REST (replayed bit for bit), alarm acknowledgement recorded,
sessions from exercises, the fault catalogue."""
from __future__ import annotations

import json
import shutil
import time

import httpx
import pytest
from websockets.sync.client import connect

from server.replay import replay
from server.testing import ServerProcess
from sim.config import CONFIG_DIR

TOKEN = "instructor-token-for-tests-0123"
SERVER_ARGS = ["--workers", "1", "--no-viser", "--scenario", "calm", "--instructor-token", TOKEN]
INSTR = {"X-Control-Token": TOKEN}


def new_session(http, **body) -> dict:
    r = http.post("/api/sessions", json={"scenario": "calm", "seed": 1, **body} if "exercise" not in body else body)
    assert r.status_code == 201, r.text
    return r.json()


def cmd(http, s, kind, body=None, token=None):
    return http.post(f"/api/sessions/{s['id']}/commands/{kind}", json=body or {},
                     headers={"X-Control-Token": token or s["control_token"]})


def events(http, s) -> list[dict]:
    return http.get(f"/api/sessions/{s['id']}/events", headers=INSTR).json()


def test_the_instructor_takes_control_and_hands_it_back(http, srv):
    s = new_session(http, trainee="Ada")
    assert http.get("/api/instructor", headers=INSTR).status_code == 200
    assert http.get("/api/instructor", headers={"X-Control-Token": s["control_token"]}).status_code == 403
    assert http.get("/api/instructor").status_code == 401
    # Only the instructor may take control or send messages.
    r = cmd(http, s, "control", {"holder": "instructor"})
    assert r.status_code == 403 and r.json()["detail"].startswith("control: only the instructor")
    assert cmd(http, s, "message", {"text": "hi"}).status_code == 403
    assert cmd(http, s, "control", {"holder": "instructor"}, TOKEN).status_code == 200
    # Now the trainee's commands are refused with the reason, the instructor's go through ...
    r = cmd(http, s, "joystick", {"surge": 0.2})
    assert r.status_code == 409
    assert r.json()["detail"] == (f"control: the instructor has control of session {s['id']}; the trainee's "
                                  "commands (joystick) are refused until the instructor hands control back")
    assert cmd(http, s, "joystick", {"surge": 0.2}, TOKEN).status_code == 200
    # ... also over the websocket, whose frames say who has control.
    with connect(f"{srv.ws_url}/ws/sessions/{s['id']}?token={s['control_token']}", open_timeout=10) as ws:
        hello = json.loads(ws.recv(timeout=5))
        while hello["type"] != "hello":
            hello = json.loads(ws.recv(timeout=5))
        assert hello["holder"] == "instructor" and hello["control"] and not hello["instructor"]
        ws.send(json.dumps({"type": "mode", "mode": "joystick"}))
        ws.send(json.dumps({"type": "ack", "key": "trip-port", "text": "Port thruster tripped"}))
        got = {}
        end = time.monotonic() + 5
        while len(got) < 2 and time.monotonic() < end:
            m = json.loads(ws.recv(timeout=5))
            if m["type"] == "state":
                assert m["session"]["holder"] == "instructor" and m["session"]["trainee"] == "Ada"
            elif m.get("command") in ("mode", "ack"):
                got[m["command"]] = m
    assert got["mode"]["type"] == "error" and "instructor has control" in got["mode"]["message"]
    assert got["ack"]["type"] == "ack"                       # acknowledging an alarm is still the trainee's
    assert http.get(f"/api/sessions/{s['id']}").json()["holder"] == "instructor"
    assert cmd(http, s, "control", {"holder": "trainee"}, TOKEN).status_code == 200
    assert cmd(http, s, "joystick", {"surge": 0.0}).status_code == 200
    log = [e["command"] for e in events(http, s)]
    assert {"type": "control", "holder": "instructor"} in log and {"type": "control", "holder": "trainee"} in log
    summary = http.get(f"/api/sessions/{s['id']}").json()
    assert summary["trainee"] == "Ada" and summary["holder"] == "trainee"
    assert summary["last_action"]["type"] == "joystick"     # the trainee's, not the instructor's


def test_an_alarm_acknowledgement_is_recorded_with_time_and_who(http):
    s = new_session(http)
    k0 = cmd(http, s, "pause").json()["step"]
    cmd(http, s, "step", {"n": 10})
    r = cmd(http, s, "ack", {"key": "pos-dev", "text": "Position deviation over 0.3 m"})
    assert r.status_code == 200 and r.json()["result"] == {"key": "pos-dev", "t": pytest.approx((k0 + 10) * 0.02),
                                                           "by": "trainee", "text": "Position deviation over 0.3 m"}
    cmd(http, s, "ack", {"key": "trip-bow"}, TOKEN)
    state = http.get(f"/api/sessions/{s['id']}/state").json()
    acks = state["session"]["acks"]
    assert acks["pos-dev"]["by"] == "trainee" and acks["trip-bow"]["by"] == "instructor"
    entry = next(e for e in events(http, s) if e["command"]["type"] == "ack")
    assert entry["step"] == k0 + 10 and entry["result"]["value"]["key"] == "pos-dev"
    assert cmd(http, s, "ack", {"key": "gnc:Observer reset: position jump 0.4 m"}).status_code == 200
    assert cmd(http, s, "ack", {"key": "two\nlines"}).status_code == 422


def test_a_scheduled_fault_a_ramp_and_a_message_replay_bit_for_bit(http):
    s = new_session(http)
    t0 = cmd(http, s, "pause").json()["t"]
    r = cmd(http, s, "fault", {"target": "bow", "mode": "runaway", "at": t0 + 0.5})
    assert r.json()["result"]["scheduled"] == {"at": pytest.approx(t0 + 0.5), "kind": "fault", "target": "bow",
                                               "mode": "runaway", "magnitude": 0.0}
    r = cmd(http, s, "environment", {"current": {"speed": 0.1, "direction_deg": 90.0}, "ramp_s": 2.0})
    assert r.status_code == 200
    assert r.json()["result"]["ramp"] == {"from_t": pytest.approx(t0), "until_t": pytest.approx(t0 + 2.0)}
    assert cmd(http, s, "message", {"text": "Watch the bow thruster", "at": t0 + 0.2}, TOKEN).status_code == 200
    cmd(http, s, "step", {"n": 50})                       # t = 1.0: half the ramp
    state = http.get(f"/api/sessions/{s['id']}/state").json()
    assert state["environment"]["current"]["speed"] == pytest.approx(0.05, abs=1e-12)
    assert state["actuators"]["bow"]["fault"] == "runaway" and state["messages"][0]["text"] == "Watch the bow thruster"
    cmd(http, s, "step", {"n": 60})
    live = http.get(f"/api/sessions/{s['id']}/state").json()
    assert live["environment"]["current"]["speed"] == 0.1
    again = replay(events(http, s), until_step=live["step"]).snapshot()
    for key in ("eta", "nu", "environment", "actuators", "messages", "sensors"):
        assert again[key] == live[key], key
    # Out of range or out of place: refused with the field.
    r = cmd(http, s, "environment", {"wind": {"speed": 1.0}, "ramp_s": 5000})
    assert r.status_code == 422 and r.json()["detail"].startswith("ramp_s")
    r = cmd(http, s, "fault", {"target": "port", "mode": "freeze", "at": 3})
    assert r.status_code == 422 and "not a fault of port" in r.json()["detail"]


def test_the_fault_catalogue_lists_every_target_with_its_modes(http):
    cat = {f["target"]: f for f in http.get("/api/faults").json()}
    assert set(cat) >= {"port", "starboard", "bow", "port_rudder", "starboard_rudder", "position", "heading",
                        "imu", "wind"}
    assert cat["bow"]["modes"] == ["none", "trip", "loss", "runaway"] and cat["bow"]["kind"] == "thruster"
    assert "freeze" in cat["heading"]["modes"] and cat["port_rudder"]["modes"] == ["none", "stuck"]


def test_the_fault_catalogue_follows_the_sessions_vessel(http):
    """?vessel= or ?session=: that vessel's thrusters and rudders by their layout names, each one a fault the
    session takes."""
    supply = [f for f in http.get("/api/faults", params={"vessel": "supply"}).json() if f["kind"] != "sensor"]
    assert [f["target"] for f in supply] == ["port_main", "stbd_main", "bow_1", "bow_2", "azimuth",
                                             "port_main_rudder", "stbd_main_rudder"]
    assert supply[4]["modes"] == ["none", "trip", "loss", "runaway"] and supply[6]["modes"] == ["none", "stuck"]
    s = new_session(http, scenario="supply-calm")
    cmd(http, s, "pause")
    by_session = http.get("/api/faults", params={"session": s["id"]}).json()
    assert [f for f in by_session if f["kind"] != "sensor"] == supply
    assert {f["target"] for f in by_session if f["kind"] == "sensor"} >= {"position", "heading", "imu", "wind"}
    for f in supply:                                     # every listed target is one the session takes
        assert cmd(http, s, "fault", {"target": f["target"], "mode": f["modes"][1], "magnitude": 0.5,
                                      "at": 1e6}).status_code == 200, f
    r = http.get("/api/faults", params={"vessel": "nope"})
    assert r.status_code == 404 and r.json()["detail"].startswith("vessel: unknown vessel 'nope' (allowed: ")
    r = http.get("/api/faults", params={"session": "0123abcd"})
    assert r.status_code == 404 and r.json()["detail"].startswith("session: unknown session")
    r = http.get("/api/faults", params={"vessel": "../etc"})
    assert r.status_code == 422 and r.json()["detail"].startswith("vessel")
    assert http.get("/api/faults", params={"vessel": "supply", "session": s["id"]}).json() == by_session
    r = http.get("/api/faults", params={"vessel": "cybership2", "session": s["id"]})
    assert r.status_code == 409 and r.json()["detail"].startswith("vessel: 'cybership2' is not the vessel of")
    http.delete(f"/api/sessions/{s['id']}", headers={"X-Control-Token": s["control_token"]})


def test_a_session_from_an_exercise_runs_its_timeline(http):
    listed = {e["name"]: e for e in http.get("/api/exercises").json()}
    assert {"drift-off", "dgnss-jump", "gyro-freeze", "wind-squall", "drive-off"} <= set(listed)
    assert all(e["valid"] for e in listed.values())
    s = new_session(http, exercise="drive-off", trainee="Grace")
    assert (s["scenario"], s["seed"], s["exercise"], s["trainee"]) == ("current", 5, "drive-off", "Grace")
    cmd(http, s, "pause")
    cmd(http, s, "step", {"n": 1})                        # the message at t = 0 has fired at the first step
    state = http.get(f"/api/sessions/{s['id']}/state").json()
    assert state["timeline"] == [{"at": 20.0, "kind": "fault", "target": "bow", "mode": "runaway",
                                  "magnitude": 0.0}]
    assert state["messages"][0] == {"t": 0.0, "text": "Exercise: drive-off. You are in Auto position. Watch the "
                                                      "thruster panel."}
    assert state["session"]["exercise"]["objectives"][0]["text"] == "stay within 0.5 m of the setpoint"
    head = events(http, s)[0]["command"]
    assert head["exercise"]["name"] == "drive-off" and head["trainee"] == "Grace"
    rows = {r["id"]: r for r in http.get("/api/sessions").json()}
    assert rows[s["id"]]["exercise"] == "drive-off" and rows[s["id"]]["trainee"] == "Grace"
    r = http.post("/api/sessions", json={"exercise": "nope"})
    assert r.status_code == 422 and r.json()["detail"].startswith("exercise: unknown exercise 'nope'")
    r = http.post("/api/sessions", json={"exercise": "drive-off", "scenario": "calm"})   # on another scenario
    assert r.status_code == 201 and r.json()["scenario"] == "calm" and r.json()["exercise"] == "drive-off"


def test_a_malformed_exercise_is_listed_invalid_and_refused(tmp_path):
    for d in ("vessels", "scenarios", "exercises"):
        (tmp_path / d).mkdir()
    shutil.copy(CONFIG_DIR / "vessels" / "cybership2.toml", tmp_path / "vessels")
    for sc in ("calm", "redundant"):
        shutil.copy(CONFIG_DIR / "scenarios" / f"{sc}.toml", tmp_path / "scenarios")
    shutil.copy(CONFIG_DIR / "exercises" / "dgnss-jump.toml", tmp_path / "exercises")
    (tmp_path / "exercises" / "broken.toml").write_text(
        'scenario = "calm"\n[[timeline]]\nt = 5\nkind = "fault"\ntarget = "bow"\nmode = "stuck"\n')
    with ServerProcess(["--workers", "1", "--no-viser", "--scenario", "calm", "--config-dir", str(tmp_path)]) as srv:
        listed = {e["name"]: e for e in httpx.get(srv.url + "/api/exercises").json()}
        r = httpx.post(srv.url + "/api/sessions", json={"exercise": "broken"})
        ok = httpx.post(srv.url + "/api/sessions", json={"exercise": "dgnss-jump"})
        log = srv.log()
    assert listed["dgnss-jump"]["valid"] and not listed["broken"]["valid"]
    err = listed["broken"]["error"]
    assert listed["broken"]["file"].endswith("broken.toml") and "broken.toml: timeline.0.fault" in err
    assert "mode: 'stuck' is not a fault of bow" in err
    assert r.status_code == 422 and r.json()["detail"].startswith("exercise: invalid: ")
    assert ok.status_code == 201
    assert any("skipped invalid exercise" in ln and "broken.toml" in ln for ln in log.splitlines())
