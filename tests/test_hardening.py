"""The server as an attacker and a careless user meet it: no write without authority (Host allow-list,
Origin, Content-Type, tokens for presets and event logs), limits (body size, JSON depth, preset count and
size, message rates), pages for large replies, and a websocket fuzz that every message survives."""
from __future__ import annotations

import json
import random
import subprocess
import sys
import threading
import time

import httpx
import orjson
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from server.engine import LOG_KEEP
from server.limits import TokenBucket, json_too_deep
from server.testing import ROOT
from sim.names import GAIN_GROUPS

INSTRUCTOR = "instructor-secret-0123456789"
# A websocket client may send 100 messages a second here (30 by default), so the fuzz gets parsed.
SERVER_ARGS = ["--workers", "2", "--no-viser", "--scenario", "calm", "--max-presets", "5",
               "--instructor-token", INSTRUCTOR, "--ws-rate", "100", "--ws-burst", "100"]


def new_session(http, seed=1) -> dict:
    r = http.post("/api/sessions", json={"scenario": "calm", "seed": seed})
    assert r.status_code == 201, r.text
    return r.json()


def token(s) -> dict:
    return {"X-Control-Token": s["control_token"]}


def delete(http, s) -> None:
    http.delete(f"/api/sessions/{s['id']}", headers=token(s))


# ---------------------------------------------------------------------- pure parts
def test_json_depth_is_measured_outside_strings():
    assert not json_too_deep('{"a": [1, [2, [3]]]}', 4)
    assert json_too_deep('{"a": [1, [2, [3]]]}', 3)
    assert not json_too_deep('{"a": "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["}', 2)
    assert not json_too_deep('{"a": "\\"[[[[[[[[[[[[[[[[[[[[[[[[[[[[["}', 2)
    assert json_too_deep("[" * 5000)


def test_token_bucket_rate_and_burst():
    now = [0.0]
    b = TokenBucket(10.0, 5, clock=lambda: now[0])
    assert sum(b.take() for _ in range(20)) == 5          # the burst, then nothing
    now[0] += 1.0
    assert sum(b.take() for _ in range(20)) == 5          # refilled at 10/s, capped at the burst
    now[0] += 0.1
    assert sum(b.take() for _ in range(20)) == 1


# ---------------------------------------------------------------------- authority
def test_cross_site_and_simple_posts_are_refused(srv, http):
    before = len(http.get("/api/sessions").json())
    r = http.post("/api/sessions", content=b'{"scenario": "calm"}', headers={"Content-Type": "text/plain"})
    assert r.status_code == 415 and r.json()["detail"].startswith("Content-Type:")
    r = http.post("/api/sessions", json={}, headers={"Origin": "http://evil.example"})
    assert r.status_code == 403 and r.json()["detail"].startswith("Origin:")
    r = http.post("/api/sessions", headers={"Origin": "http://evil.example"})      # a body-less no-cors POST
    assert r.status_code == 403
    assert len(http.get("/api/sessions").json()) == before
    s = new_session(http)                                 # the console's own pages may write
    r = http.post(f"/api/sessions/{s['id']}/commands/pause", json={}, headers={"Origin": srv.url, **token(s)})
    assert r.status_code == 200
    delete(http, s)


def test_foreign_host_is_refused_rest_and_websocket(srv, http):
    r = http.get("/api/health", headers={"Host": "evil.example:8765"})
    assert r.status_code == 421 and r.json()["detail"].startswith("Host:")
    r = http.get("/", headers={"Host": "evil.example"})
    assert r.status_code == 421
    assert http.get("/api/health", headers={"Host": f"localhost:{srv.port}"}).status_code == 200
    s = new_session(http)
    with pytest.raises(InvalidStatus) as e:
        connect(f"{srv.ws_url}/ws/sessions/{s['id']}", open_timeout=10,
                additional_headers={"Host": "evil.example"}, origin="http://evil.example")
    assert e.value.response.status_code == 403
    delete(http, s)


def test_presets_need_a_token_and_only_their_author_changes_them(http):
    a, b = new_session(http), new_session(http)
    body = {"name": "soft", "gains": {"controller": {"omega_x": 0.5}}}
    assert http.post("/api/presets", json=body).status_code == 401
    assert http.post("/api/presets", json=body, headers={"X-Control-Token": "guess"}).status_code == 403
    assert http.post("/api/presets", json=body, headers=token(a)).status_code == 201
    # Another session may not replace or delete it; its author and the instructor may.
    r = http.post("/api/presets", json={**body, "gains": {"controller": {"omega_x": 2.9}}}, headers=token(b))
    assert r.status_code == 403 and "another control token" in r.json()["detail"]
    assert http.delete("/api/presets/soft", headers=token(b)).status_code == 403
    assert http.post("/api/presets", json=body, headers=token(a)).status_code == 201
    assert http.delete("/api/presets/soft", headers={"X-Control-Token": INSTRUCTOR}).status_code == 200
    # The DP system's own presets are read-only, and no user preset takes their names.
    r = http.post("/api/presets", json={**body, "name": "high"}, headers=token(a))
    assert r.status_code == 409 and "read-only" in r.json()["detail"]
    assert http.delete("/api/presets/high", headers=token(a)).status_code == 409
    # Count and size are bounded.
    for i in range(5):
        assert http.post("/api/presets", json={**body, "name": f"p{i}"}, headers=token(a)).status_code == 201
    r = http.post("/api/presets", json={**body, "name": "p5"}, headers=token(a))
    assert r.status_code == 409 and "at most 5" in r.json()["detail"]
    r = http.post("/api/presets", json={"name": "big", "gains": {"controller": {f"g{i}": 1.0 for i in range(900)}}},
                  headers=token(a))
    assert r.status_code in (413, 422), r.text
    page = http.get("/api/presets", params={"offset": 1, "limit": 2})
    assert [p["name"] for p in page.json()] == ["p1", "p2"] and page.headers["X-Total-Count"] == "5"
    for i in range(5):
        assert http.delete(f"/api/presets/p{i}", headers=token(a)).status_code == 200
    delete(http, a)
    delete(http, b)


def test_event_log_needs_a_token_and_comes_in_pages(http):
    s = new_session(http)
    for w in (0.5, 0.6, 0.7):
        r = http.post(f"/api/sessions/{s['id']}/commands/gains", json={"group": "controller",
                                                                       "values": {"omega_x": w}}, headers=token(s))
        assert r.status_code == 200, r.text
    url = f"/api/sessions/{s['id']}/events"
    assert http.get(url).status_code == 401
    assert http.get(url, headers={"X-Control-Token": "guess"}).status_code == 403
    assert len(http.get(url, headers={"X-Control-Token": INSTRUCTOR}).json()) == 4
    r = http.get(url, params={"since": 1, "limit": 2}, headers=token(s))
    assert [e["command"]["values"]["omega_x"] for e in r.json()] == [0.5, 0.6]
    assert (r.headers["X-Total-Count"], r.headers["X-First-Index"], r.headers["X-Next-Since"]) == ("4", "0", "3")
    delete(http, s)


# ---------------------------------------------------------------------- limits
def test_bodies_are_bounded_in_size_depth_and_type(srv, http):
    r = http.post("/api/sessions", content=b"[" * 5000, headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and "nested deeper" in r.json()["detail"]
    r = http.post("/api/sessions", content=b" " * 100_000, headers={"Content-Type": "application/json"})
    assert r.status_code == 413 and "65536" in r.json()["detail"]

    def chunks():                                        # no Content-Length: counted while it streams
        for _ in range(100):
            yield b" " * 1000
    r = httpx.post(srv.url + "/api/sessions", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413
    r = http.post("/api/sessions", content=b"null", headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and "null" in r.json()["detail"]
    s = new_session(http)
    for body in ({"method": "rudder", "alpha_max_deg": False}, {"method": "rudder", "alpha_max_deg": "20"}):
        r = http.post(f"/api/sessions/{s['id']}/commands/allocation", json=body, headers=token(s))
        assert r.status_code == 422 and r.json()["detail"].startswith("alpha_max_deg:"), r.text
    r = http.post(f"/api/sessions/{s['id']}/commands/gains", json={"group": "observer", "values": {"zeta": True}},
                  headers=token(s))
    assert r.status_code == 422 and "zeta" in r.json()["detail"]
    r = http.get("/api/sessions", params={"limit": 1})
    assert len(r.json()) == 1 and int(r.headers["X-Total-Count"]) >= 1
    delete(http, s)


def test_openapi_references_resolve_and_carry_the_gain_schema(http):
    spec = http.get("/openapi.json").json()
    text = json.dumps(spec)
    refs = {r.split('"')[0] for r in text.split('"$ref": "')[1:]}
    schemas = spec["components"]["schemas"]
    assert refs and all(r.startswith("#/components/schemas/") and r.rsplit("/", 1)[1] in schemas for r in refs)
    gains = schemas["GainsCmd"]["oneOf"]              # the DP system's own gain schema, once a worker told it
    assert {g["properties"]["group"]["const"] for g in gains} == set(GAIN_GROUPS)


# ---------------------------------------------------------------------- websocket fuzz
def fuzz_messages(rng: random.Random) -> list:
    """Random bytes, truncated, huge and deeply nested JSON, wrong types, NaN and ±inf: none valid."""
    good = json.dumps({"type": "joystick", "surge": 0.1, "sway": 0.0, "yaw": 0.0})
    out: list = []
    for i in range(200):
        out.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 64))))
        out.append(good[:rng.randint(1, len(good) - 1)])
        kind = i % 8
        if kind == 0:
            out.append(json.dumps({"type": "joystick", "surge": "x" * 200_000}))
        elif kind == 1:
            out.append("[" * rng.randint(20, 5000) + "]" * rng.randint(0, 20))
        elif kind == 2:
            out.append(json.dumps({"type": "setpoint", "north": [1, 2], "east": {"a": None}}))
        elif kind == 3:
            bad = rng.choice(["NaN", "Infinity", "-Infinity"])
            out.append(f'{{"type": "joystick", "surge": {bad}, "sway": 0, "yaw": 0}}')
        elif kind == 4:
            out.append(json.dumps({"type": rng.choice([None, 5, [], "warp", ""]), "surge": 0.1}))
        elif kind == 5:
            out.append(json.dumps({"type": "subscribe", "rate": rng.choice([True, "fast", -1, 1e9])}))
        elif kind == 6:
            out.append(json.dumps([{"type": "pause"}]))
        else:
            out.append(json.dumps({"type": "speed", "factor": rng.choice([False, 0, 1e308, "2"])}))
    return out


class Watcher(threading.Thread):
    """A second client of the same session: frame arrival times."""

    def __init__(self, url: str):
        super().__init__(daemon=True)
        self.url, self.times, self.stop = url, [], threading.Event()

    def run(self):
        with connect(self.url, open_timeout=10) as ws:
            while not self.stop.is_set():
                try:
                    m = ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                if m.startswith('{"type":"state"'):
                    self.times.append(time.monotonic())

    def rate(self, t0: float, t1: float) -> float:
        return sum(t0 <= t < t1 for t in self.times) / (t1 - t0)


def test_websocket_fuzz_every_message_answered_and_others_unaffected(srv, http):
    s = new_session(http, seed=4)
    watcher = Watcher(f"{srv.ws_url}/ws/sessions/{s['id']}?rate=20")
    watcher.start()
    time.sleep(3.0)
    t0 = time.monotonic()
    time.sleep(2.0)
    normal = watcher.rate(t0, time.monotonic())
    step0 = http.get(f"/api/sessions/{s['id']}").json()["step"]
    msgs = fuzz_messages(random.Random(13))
    flood = [json.dumps({"type": "joystick", "surge": 0.001 * i, "sway": 0.0, "yaw": 0.0}) for i in range(1000)]
    replies: list[dict] = []
    with connect(f"{srv.ws_url}/ws/sessions/{s['id']}?rate=1&token={s['control_token']}", open_timeout=10,
                 max_size=None, max_queue=None) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        t1 = time.monotonic()
        for i, m in enumerate(msgs):                      # within the rate: each one is parsed and refused
            ws.send(m)
            time.sleep(max(0.0, t1 + i / 90 - time.monotonic()))
        time.sleep(1.0)
        t_flood = time.monotonic()
        for m in flood:                                   # 1000 messages in (well under) a second
            ws.send(m)
        flood_s = time.monotonic() - t_flood
        end = time.monotonic() + 30
        while len(replies) < len(msgs) + len(flood) and time.monotonic() < end:
            m = json.loads(ws.recv(timeout=10))
            if m["type"] in ("ack", "error"):
                replies.append(m)
        t2 = time.monotonic()
    during = watcher.rate(t1, t2)
    watcher.stop.set()
    kinds = [r["type"] for r in replies]
    assert len(replies) == len(msgs) + len(flood), f"{len(replies)} replies to {len(msgs) + len(flood)} messages"
    assert flood_s < 1.0
    limited = sum("rate limit" in r.get("message", "") or "still being applied" in r.get("message", "")
                  for r in replies)
    acks = kinds.count("ack")
    assert limited > 700 and 50 < acks < 300 and acks + limited == len(flood), (limited, acks)
    assert all("internal error" not in r.get("message", "") for r in replies)
    texts = {r.get("message", "").split(":")[0] for r in replies if r["type"] == "error"}
    assert {"malformed JSON", "message", "rate limit"} <= texts, texts
    assert http.get(f"/api/sessions/{s['id']}").json()["step"] > step0            # still stepping
    assert abs(during - normal) <= 0.1 * normal, (normal, during)
    delete(http, s)


def test_frames_forced_by_commands_stay_within_the_clients_rate(srv, http):
    s = new_session(http, seed=6)
    with connect(f"{srv.ws_url}/ws/sessions/{s['id']}?rate=20&token={s['control_token']}", open_timeout=10,
                 max_queue=None) as ws:
        ws.send(json.dumps({"type": "mode", "mode": "joystick"}))
        time.sleep(1.0)
        try:
            while True:                                   # what arrived meanwhile is not in the window
                ws.recv(timeout=0.02)
        except TimeoutError:
            pass
        frames, t0 = 0, time.monotonic()
        i = 0
        while time.monotonic() - t0 < 3.0:               # 60 commands a second, each forcing a frame out early
            ws.send(json.dumps({"type": "joystick", "surge": 0.01 * (i % 50), "sway": 0.0, "yaw": 0.0}))
            i += 1
            end = t0 + i / 60
            while (left := end - time.monotonic()) > 0:
                try:
                    frames += ws.recv(timeout=left).startswith('{"type":"state"')
                except TimeoutError:
                    break
        wall = time.monotonic() - t0
    assert i >= 170 and frames <= 20 * wall / 0.95 + 1, (frames, wall)
    assert frames >= 15 * wall, (frames, wall)
    delete(http, s)


# ---------------------------------------------------------------------- no request stalls the frames
LOAD = """
import sys, time, httpx, json
url, sid, tok, n = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
h = {"X-Control-Token": tok}
end = time.monotonic() + 3.0         # at least this long, however fast the machine, so the gap check means something
with httpx.Client(base_url=url, timeout=30) as c:
    if n == 0:                       # read the large event log, page after page, again and again
        passes = 0
        while passes < 15 or time.monotonic() < end:
            since = 0
            while True:
                r = c.get(f"/api/sessions/{sid}/events", params={"since": since, "limit": 2000}, headers=h)
                rows = r.json()
                if not rows:
                    break
                since = int(r.headers["X-Next-Since"])
            passes += 1
    else:                            # post presets (most are refused at the count limit, after the checks)
        body = {"controller": {"omega_x": 0.5, "omega_y": 0.6, "zeta_x": 1.0}, "observer": {"zeta": 0.1}}
        i = 0
        while i < n or time.monotonic() < end:
            c.post("/api/presets", json={"name": f"load{i}", "gains": body}, headers=h)
            i += 1
"""


def test_large_reads_and_preset_floods_do_not_stall_another_clients_frames():
    from server.testing import ServerProcess
    args = ["--workers", "2", "--no-viser", "--scenario", "calm", "--ws-rate", "10000", "--ws-burst", "10000",
            "--command-rate", "5000"]
    with ServerProcess(args) as srv, httpx.Client(base_url=srv.url, timeout=20) as http:
        big, mine = new_session(http, 1), new_session(http, 2)
        with connect(f"{srv.ws_url}/ws/sessions/{big['id']}?rate=1&token={big['control_token']}",
                     max_queue=None) as ws:               # the largest log a session keeps in memory
            acks = 0
            for i in range(100):
                for j in range(60):
                    ws.send(json.dumps({"type": "setpoint", "north": 0.001 * j, "east": 0.002 * i,
                                        "heading_deg": 0.01 * (i + j)}))
                replies = 0
                while replies < 60:
                    m = json.loads(ws.recv(timeout=30))
                    replies += m["type"] in ("ack", "error")
                    acks += m["type"] == "ack"
                    assert m["type"] != "error", m
        assert acks == 6000
        r = http.get(f"/api/sessions/{big['id']}/events", params={"limit": LOG_KEEP}, headers=token(big))
        assert len(r.json()) == LOG_KEEP and r.headers["X-First-Index"] != "0"     # the bound: older ones dropped
        watcher = Watcher(f"{srv.ws_url}/ws/sessions/{mine['id']}?rate=20")
        watcher.start()
        time.sleep(2.0)
        t0 = time.monotonic()
        loads = [subprocess.Popen([sys.executable, "-c", LOAD, srv.url, big["id"], big["control_token"], str(n)],
                                  cwd=ROOT) for n in (0, 1000)]
        for p in loads:
            assert p.wait(120) == 0
        t1 = time.monotonic()
        watcher.stop.set()
        watcher.join(5)
        times = [t for t in watcher.times if t0 <= t <= t1]
        gaps = [b - a for a, b in zip(times, times[1:])]
    assert t1 - t0 > 2.0 and len(times) > 20 * (t1 - t0) * 0.8
    print(f"longest gap between frames {max(gaps) * 1000:.0f} ms over {t1 - t0:.1f} s")
    assert max(gaps) < 0.150, f"longest gap between frames {max(gaps) * 1000:.0f} ms over {t1 - t0:.1f} s"


def test_an_event_log_entry_holds_no_more_memory_than_its_text():
    """The web process keeps up to LOG_KEEP entries per session: each must cost about its length, not the
    4 kB output buffer orjson's own bytes object keeps (a soak of 20 sessions grew by 0.7 MB a minute)."""
    import tracemalloc

    from server.engine import log_entry
    entry = {"step": 1234, "t": 24.68, "command": {"type": "joystick", "surge": 0.1, "sway": 0.0, "yaw": 0.0},
             "result": {"ok": True, "value": {"surge": 0.1, "sway": 0.0, "yaw": 0.0}}}
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        kept = [log_entry({**entry, "step": i}) for i in range(1000)]
        per_entry = (tracemalloc.get_traced_memory()[0] - before) / len(kept)
    finally:
        tracemalloc.stop()
    assert orjson.loads(kept[7]) == {**entry, "step": 7}
    assert per_entry < len(kept[0]) + 100, per_entry
