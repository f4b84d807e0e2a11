"""Server parts without sockets: command validation, the real-time clock, replay, frame dropping, hull."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from server.commands import CommandError, parse_command
from server.guard import origin_allowed
from server.host import Host
from server.hull import hull_mesh, quat_from_euler, rotate, vessel_pose
from server.replay import ReplayMismatch, replay
from server.session import Session, apply_command, joystick_capacity, new_simulation
from server.streaming import ClientStream

ROOT = Path(__file__).resolve().parent.parent


def err(kind, data):
    with pytest.raises(CommandError) as e:
        parse_command(kind, data)
    return e.value


# ---------------------------------------------------------------------- commands
def test_commands_name_the_field_and_range():
    e = err("joystick", {"surge": 1.5, "sway": 0, "yaw": 0})
    assert e.status == 422 and e.message.startswith("surge:") and "[-1, 1]" in e.message
    e = err("joystick", {"surge": float("nan")})
    assert "surge" in e.message and "finite" in e.message
    e = err("setpoint", {"north": 1.0, "east": float("inf")})
    assert e.message.startswith("east:") and "finite" in e.message
    e = err("speed", {"factor": 100})
    assert "factor" in e.message and "[0.1, 20]" in e.message
    e = err("gains", {"group": "controller", "values": {"omega_x": float("nan")}})
    assert "omega_x" in e.message and "finite" in e.message
    assert err("nope", {}).status == 400
    assert "allowed" in err("nope", {}).message
    assert "extra" in err("pause", {"x": 1}).message.lower()
    assert err("mode", {"mode": "warp"}).message.startswith("mode:")
    assert parse_command("setpoint", {"north": 1, "east": 2}) == \
        {"type": "setpoint", "north": 1.0, "east": 2.0, "heading_deg": 0.0}
    assert parse_command("environment", {"waves": {"hs": 0.02}}) == {"type": "environment", "waves": {"hs": 0.02}}


def test_apply_checks_vessel_limits_and_environment_ranges():
    sim, dp, _ = new_simulation("calm", 1)
    with pytest.raises(CommandError) as e:
        apply_command(sim, dp, parse_command("actuators", {"omega": [31, 0, 0]}))
    assert e.value.message.startswith("omega.0:") and "[-30, 30] rev/s" in e.value.message
    with pytest.raises(CommandError) as e:
        apply_command(sim, dp, parse_command("environment", {"waves": {"hs": 3.0}}))
    # 16 m at full scale, 16/70 = 0.2286 m on the 1:70 model
    assert "waves.hs" in e.value.message and "[0, 0.2286] m" in e.value.message and "λ = 70" in e.value.message
    assert e.value.status == 409                     # valid (the field's range is 0-16 m), not for this vessel
    with pytest.raises(CommandError) as e:
        apply_command(sim, dp, parse_command("actuators", {"omega": [1.0, 1.0, 0.0, 0.0, 0.0]}))
    assert e.value.status == 409 and e.value.message.startswith("omega: give 3 shaft speeds") \
        and "(port, starboard, bow)" in e.value.message
    with pytest.raises(CommandError) as e:
        apply_command(sim, dp, parse_command("gains", {"group": "controller", "values": {"omega_x": 10.0}}))
    assert "omega_x" in e.value.message and "3" in e.value.message


def test_joystick_stopgap_without_dp_scales_by_capacity():
    sim, dp, reason = new_simulation("calm", 1, use_dp=False)
    assert dp is None and reason
    cap = joystick_capacity(sim.vessel)
    # Both mains at ω_max ahead (E.5): 2 k_Tp ω² = 2 · 3.74e-3 · 30² N.
    assert cap[0] == pytest.approx(2 * 3.74e-3 * 900)
    apply_command(sim, dp, parse_command("joystick", {"surge": 0.5, "sway": -1.0, "yaw": 0.0}))
    sim.step()
    assert sim.tau_thr == pytest.approx((0.5 * cap[0], -cap[1], 0.0))
    with pytest.raises(CommandError) as e:
        apply_command(sim, dp, parse_command("mode", {"mode": "joystick"}))
    assert e.value.status == 503 and "not available" in e.value.message


# ---------------------------------------------------------------------- real-time clock
class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_realtime_loop_never_drifts_and_follows_speed_and_pause():
    clock = FakeClock()
    first = _NullConn()
    host = Host(conn=first, use_dp=False, clock=clock)
    host.op_create(sid="a", scenario="calm", seed=1)
    rs = host.sessions["a"]
    rng = np.random.default_rng(0)
    elapsed = 0.0
    for _ in range(300):                  # irregular wake-ups, ~20 s in all
        dt = float(rng.uniform(0.0, 0.15))
        clock.t += dt
        elapsed += dt
        for _ in range(3):                # catch-up is capped per pass; extra passes take no extra step
            host._step_due(clock.t)
        # Exactly the steps due by now: no drift, no running ahead.
        assert rs.s.sim.step_count == math.floor(elapsed / 0.02 + 1e-9)
    k0 = rs.s.sim.step_count
    host.op_command(sid="a", cmd={"type": "speed", "factor": 4.0})
    clock.t += 1.0
    for _ in range(60):
        host._step_due(clock.t)
    assert rs.s.sim.step_count == k0 + 200
    host.op_command(sid="a", cmd={"type": "pause"})
    clock.t += 5.0
    host._step_due(clock.t)
    assert rs.s.sim.step_count == k0 + 200
    host.conn = _NullConn()
    out = host.op_command(sid="a", cmd={"type": "step", "n": 3})
    assert out["step"] == k0 + 203
    host.op_command(sid="a", cmd={"type": "resume"})
    with pytest.raises(CommandError) as e:              # single steps only while paused
        host.op_command(sid="a", cmd={"type": "step", "n": 1})
    assert e.value.status == 409
    clock.t += 0.02
    host._step_due(clock.t)
    assert rs.s.sim.step_count == k0 + 207             # resumed from now at speed 4: nothing skipped or repeated
    host._ship()
    logged = [*first.logged, *host.conn.logged, *rs.s.events]
    assert host.lat_count > 0 and [e["command"]["type"] for e in logged[1:]] == ["speed", "pause", "step", "resume"]


def test_far_behind_session_is_reanchored_not_spiralling():
    clock = FakeClock()
    host = Host(conn=_NullConn(), use_dp=False, clock=clock)
    host.op_create(sid="a", scenario="calm", seed=1)
    clock.t += 5.0                         # e.g. the machine was suspended
    host._step_due(clock.t)
    assert host.overruns == 1 and host.sessions["a"].s.sim.step_count == 0
    clock.t += 0.1
    host._step_due(clock.t)
    assert host.sessions["a"].s.sim.step_count == 5


class _NullConn:
    def __init__(self):
        self.logged = []          # the event-log entries the worker shipped

    def send(self, msg):
        if msg[0] == "log":
            self.logged += [e for _, e in msg[2]]


# ---------------------------------------------------------------------- replay
def test_replay_reproduces_the_session_bit_for_bit():
    s = Session("x", "training", 7)
    script = {10: {"type": "mode", "mode": "joystick"},
              11: {"type": "joystick", "surge": 0.6, "sway": -0.2, "yaw": 0.1},
              60: {"type": "environment", "current": {"speed": 0.05}},
              90: {"type": "mode", "mode": "auto_position"},
              91: {"type": "setpoint", "north": 0.3, "east": -0.1, "heading_deg": 10.0},
              120: {"type": "gains", "group": "controller", "values": {"omega_x": 0.9}},
              130: {"type": "fault", "target": "position", "mode": "jump", "magnitude": 0.05},
              140: {"type": "gains", "group": "controller", "values": {"omega_x": 9.0}},   # refused
              150: {"type": "preset", "name": "pid"}}
    for k in range(200):
        if k in script:
            try:
                s.apply(parse_command(script[k]["type"], {a: b for a, b in script[k].items() if a != "type"}))
            except CommandError:
                pass
        s.sim.step()
    live = json.loads(json.dumps(s.sim.snapshot()))
    events = json.loads(json.dumps(s.events))       # as GET /events delivers them
    assert events[-1]["step"] == 150 and not events[-2]["result"]["ok"]
    again = json.loads(json.dumps(replay(events, until_step=200).snapshot()))
    assert again == live
    # A log that does not match the code is detected, not silently replayed.
    events[-2]["result"]["ok"] = True
    with pytest.raises(ReplayMismatch):
        replay(events, until_step=200)


@pytest.mark.parametrize("twin", [None, {"a": {"allocation": "pinv"}, "b": {"allocation": "rudder"}}])
def test_checkpoint_then_log_restores_the_session_bit_for_bit(twin):
    # What a worker failure's restore does (server/host.py op_restore): the checkpoint, then the log since.
    from server.replay import run_to
    live = Session("x", "training", 5, twin=twin)
    live.apply(parse_command("mode", {"mode": "joystick"}))
    live.apply(parse_command("joystick", {"surge": 0.5, "sway": 0.1, "yaw": -0.2}))
    for _ in range(150):
        live.sim.step()
    blob, since = live.checkpoint(), live.n_events
    head = live.events[0]["command"]
    for k in range(150, 300):
        if k == 200:
            live.apply(parse_command("setpoint", {"north": 0.2, "east": -0.1}))
            live.apply(parse_command("environment", {"current": {"speed": 0.04}}))
        live.sim.step()
    back = Session.restore("x", head, blob, since)
    run_to(back.sim, back.dp, back.dp_reason, live.events[since:], 300)
    assert json.dumps(back.sim.snapshot()) == json.dumps(live.sim.snapshot())
    from_seed = Session.restore("x", head, None, 1)          # no checkpoint: the whole log from the seed
    run_to(from_seed.sim, from_seed.dp, from_seed.dp_reason, live.events[1:], 300)
    assert json.dumps(from_seed.sim.snapshot()) == json.dumps(live.sim.snapshot())


# ---------------------------------------------------------------------- streaming
class _WS:
    def __init__(self):
        self.sent = []

    async def send_text(self, text):
        self.sent.append(text)


def test_client_decimates_to_its_rate_and_counts_drops():
    c = ClientStream(_WS(), "s", rate=10.0, can_control=False)
    # Frames published at 20 Hz on the 50 Hz step grid (40/60 ms apart): a 10 Hz client takes every other.
    walls = np.cumsum([0.0] + [0.04, 0.06] * 50)
    taken = 0
    for w in walls:
        before = c.frame
        c.offer(f"f{w}", float(w), 20.0)
        if c.frame is not before:
            taken += 1
            c.frame = None              # the sender took it
    assert taken == pytest.approx(len(walls) / 2, abs=1)
    assert c.dropped == 0
    # A stalled client: frames pile onto the single slot, each replaced one counts as dropped.
    for i, w in enumerate(walls[-1] + 0.1 * np.arange(1, 11)):
        c.offer(f"g{i}", float(w), 20.0)
    assert c.frame == "g9" and c.dropped == 9


def test_origin_check_same_host_only():
    assert origin_allowed(None, "127.0.0.1:8000", ())
    assert origin_allowed("http://127.0.0.1:8000", "127.0.0.1:8000", ())
    assert not origin_allowed("http://evil.example", "127.0.0.1:8000", ())
    assert not origin_allowed("http://127.0.0.1:9000", "127.0.0.1:8000", ())
    assert origin_allowed("http://evil.example", "127.0.0.1:8000", ("http://evil.example",))


# ---------------------------------------------------------------------- 3D geometry
def test_hull_mesh_has_the_main_dimensions():
    v, f = hull_mesh(1.255, 0.29, 0.11, freeboard=0.07)
    assert v[:, 0].max() - v[:, 0].min() == pytest.approx(1.255, abs=1e-6)
    assert v[:, 1].max() - v[:, 1].min() == pytest.approx(0.29, abs=1e-6)
    assert v[:, 2].max() == pytest.approx(0.11, abs=1e-6)      # keel at the draft (z down)
    assert v[:, 2].min() == pytest.approx(-0.07, abs=1e-6)     # deck at the freeboard
    assert f.max() < len(v) and f.min() >= 0
    # Closed surface: every edge is shared by exactly two triangles.
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)
    assert np.allclose(v[:, 1].mean(), 0.0, atol=1e-6)          # port/starboard symmetric


def test_quaternion_is_the_zyx_rotation():
    q = quat_from_euler(0.0, 0.0, math.pi / 2)
    assert rotate(q, [1, 0, 0]) == pytest.approx([0, 1, 0], abs=1e-12)    # bow to the east at ψ = 90°
    q = quat_from_euler(0.1, 0.0, 0.0)
    assert rotate(q, [0, 1, 0]) == pytest.approx([0, math.cos(0.1), math.sin(0.1)], abs=1e-12)  # roll to stbd
    q = quat_from_euler(0.2, -0.3, 1.0)
    assert sum(x * x for x in q) == pytest.approx(1.0)
    pos, q = vessel_pose({"eta": [1.0, 2.0, 0.5], "attitude": {"heave": 0.01, "roll": 0.0, "pitch": 0.0}})
    assert pos == (1.0, 2.0, 0.01) and q == pytest.approx(quat_from_euler(0, 0, 0.5))


# ---------------------------------------------------------------------- structure
def test_openapi_describes_every_body_and_response():
    from server.app import create_app
    from server.settings import Settings
    spec = create_app(Settings(viser=False, workers=1, worker_mode="thread")).openapi()   # no lifespan needed
    schemas = spec["components"]["schemas"]
    posts = 0
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            where = f"{method.upper()} {path}"
            if method == "post":
                posts += 1
                body = op.get("requestBody", {}).get("content", {}).get("application/json", {}).get("schema")
                assert body and body["$ref"].split("/")[-1] in schemas, f"{where}: no request-body schema"
            ok = [c for code, c in op["responses"].items() if code.startswith("2")]
            assert ok and all(c.get("content") for c in ok), f"{where}: success answer not described"
            codes = set(op["responses"])
            assert "421" in codes and not {"4XX", "5XX", "default"} & codes, f"{where}: {sorted(codes)}"
            if method in ("post", "delete"):     # the guard's refusals (server/guard.py) are documented
                assert {"403", "413"} <= codes, f"{where}: {sorted(codes)}"
            for code, c in op["responses"].items():   # errors are {"detail": "<field>: ..."}, not FastAPI's list
                if code[0] in "45" and where != "GET /api/health":
                    ref = c["content"]["application/json"]["schema"]["$ref"]
                    assert ref.endswith("/ErrorDetail"), f"{where}: {code} is {ref}"
    assert posts >= 16        # sessions, 13 commands, presets, thesis run
    assert "HTTPValidationError" not in schemas
    mode = spec["paths"]["/api/sessions/{sid}/commands/mode"]["post"]
    assert mode["security"] == [{"ControlToken": []}]
    assert {"401", "403", "404", "409", "422", "429", "503", "504"} <= set(mode["responses"])
    assert "$defs" not in json.dumps(spec)
    assert schemas["ModeCmd"]["properties"]["mode"]["enum"][0] == "standby"


def test_session_workers_and_the_job_helper_never_import_the_web_framework():
    # What a worker process runs (server/host.py), a twin session and its log export included, and the
    # job helper's module: none may pull in FastAPI/Starlette (startup time and memory per process).
    code = """
import sys
from server.host import Host
import server.twin_jobs
class Conn:
    def send(self, msg): pass
h = Host(Conn())
h.op_create(sid="a", scenario="calm", seed=1)
h.op_create(sid="b", scenario="calm", seed=1, twin={"a": {"allocation": "pinv"}, "b": {"allocation": "rudder"}})
h._step_due(h.clock() + 0.1)
h.op_twin_log(sid="b"); h.op_gains(sid="a"); h.op_command(sid="a", cmd={"type": "pause"})
bad = sorted(m for m in sys.modules if m.split(".")[0] in ("fastapi", "starlette", "uvicorn"))
assert not bad, bad
"""
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


def test_settings_from_flags_over_environment_over_defaults(monkeypatch):
    from server.__main__ import load_settings
    monkeypatch.setenv("PORT", "8010")
    monkeypatch.setenv("VISER_PORT", "8011")
    monkeypatch.setenv("DP_MAX_SESSIONS", "7")
    s = load_settings([])
    assert (s.port, s.viser_port, s.max_sessions, s.viser, s.scenario) == (8010, 8011, 7, True, "training")
    s = load_settings(["--port", "9000", "--no-viser", "--allow-origin", "http://a", "--allow-origin", "http://b",
                       "--hdri", "city", "--idle-timeout", "0", "--no-dp", "--worker-mode", "thread"])
    assert (s.port, s.viser, s.allow_origin, s.hdri, s.idle_timeout, s.dp, s.worker_mode) == \
        (9000, False, ["http://a", "http://b"], "city", 0.0, False, "thread")


def test_a_bad_setting_is_one_line_naming_it():
    for args, expect in ((["--port", "70000"], "port:"), (["--scenario", "atlantis"], "unknown scenario"),
                         (["--max-sessions", "0"], "max_sessions:")):
        p = subprocess.run([sys.executable, "-m", "server", *args], cwd=ROOT, capture_output=True, text=True,
                           timeout=60)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and expect in lines[0] and "Traceback" not in p.stderr, p.stderr
    p = subprocess.run([sys.executable, "-m", "server", "--port", "70000"], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert "allowed range [0, 65535]" in p.stderr
