"""The recording database (server/store.py) and recorded sessions (server/recording.py), on SQLite and on
PostgreSQL: every test of this file runs on both (the PostgreSQL ones are skipped, with the reason, only
where Debian's postgresql-15 binaries are absent: `make install-test` installs them).

- the schema: a fresh database, and a database of schema version 1 opened (upgraded) by this code;
- durability: a command's answer waits for the commit of its log entries; a failed write never stops it;
- replay: a 5-minute session with joystick, mode, setpoint, gain and fault commands, its frames recomputed
  from the recording equal the live frames at 10 random steps, bit for bit; so do those of its export,
  imported again; corrupt files are refused (422) and change nothing;
- the debrief's figures against hand-derived ones (reaction time, energy scaling, mode times).
"""
from __future__ import annotations

import asyncio
import random
import threading
import time

import httpx
import orjson
import pytest
from sqlalchemy import create_engine, func, select, text

from server import store as S
from server.testing import PostgresServer, ServerProcess

TOKEN = "instructor-token-for-recording-tests"
BACKENDS = ["sqlite", "postgresql"]


@pytest.fixture(scope="module")
def pg():
    why = PostgresServer.missing()
    if why:
        yield None
        return
    with PostgresServer() as server:
        yield server


@pytest.fixture(params=BACKENDS)
def db_url(request, pg, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'rec.db'}"
    if pg is None:
        pytest.skip(PostgresServer.missing())
    return pg.new_database()


@pytest.fixture(scope="module", params=BACKENDS)
def srv(request, pg, tmp_path_factory):
    """One server per backend for the module (1 worker, no 3D view, the instructor's token)."""
    args = ["--workers", "1", "--no-viser", "--instructor-token", TOKEN, "--idle-timeout", "0"]
    if request.param == "sqlite":
        args += ["--data-dir", str(tmp_path_factory.mktemp("data"))]
    elif pg is None:
        pytest.skip(PostgresServer.missing())
    else:
        args += ["--database-url", pg.new_database()]
    with ServerProcess(args) as s:
        s.backend = request.param
        yield s


INSTR = {"X-Control-Token": TOKEN}


# ---------------------------------------------------------------------------------------------- schema
def test_fresh_database_has_the_current_schema(db_url):
    eng = S.open_store(db_url)
    assert S.schema_version(eng) == S.SCHEMA_VERSION == 2
    with eng.connect() as conn:
        names = set(__import__("sqlalchemy").inspect(conn).get_table_names())
    assert {"meta", "sessions", "events", "checkpoints", "alarms", "presets", "results"} <= names
    S.open_store(db_url).dispose()         # opening again changes nothing
    assert S.schema_version(eng) == 2
    eng.dispose()


def test_a_version_1_database_opens_and_is_upgraded(db_url):
    old = create_engine(db_url)
    head = {"type": "session", "scenario": "calm", "seed": 4, "dp": True}
    entries = [{"step": 0, "t": 0.0, "command": head, "result": {"ok": True}},
               {"step": 40, "t": 0.8, "command": {"type": "mode", "mode": "nonsense"},
                "result": {"ok": False, "status": 409, "error": "mode: refused"}},
               {"step": 75, "t": 1.5, "command": {"type": "actuators", "omega": [3.0, 3.0, 0.0],
                                                  "delta_deg": [0.0, 0.0]}, "result": {"ok": True, "value": {}}},
               {"step": 90, "t": 1.8, "command": {"type": "pause"}, "result": {"ok": True, "value": {}}}]
    with old.begin() as conn:
        for ddl in S.V1_DDL:
            conn.execute(text(ddl))
        conn.execute(text("INSERT INTO sessions (id, scenario, seed, head, started_at) VALUES "
                          "('old1', 'calm', 4, :head, 1000.0)"), {"head": orjson.dumps(head).decode()})
        for i, e in enumerate(entries):
            conn.execute(text("INSERT INTO events (session_id, idx, step, t, type, entry) VALUES "
                              "('old1', :i, :step, :t, :type, :entry)"),
                         {"i": i, "step": e["step"], "t": e["t"], "type": e["command"]["type"],
                          "entry": orjson.dumps(e).decode()})
    old.dispose()
    eng = S.open_store(db_url)
    assert S.schema_version(eng) == 2
    with eng.connect() as conn:
        row = conn.execute(select(S.sessions).where(S.sessions.c.id == "old1")).mappings().one()
        oks = conn.execute(select(S.events.c.ok).where(S.events.c.session_id == "old1")
                           .order_by(S.events.c.idx)).scalars().all()
        assert conn.execute(select(func.count()).select_from(S.checkpoints)).scalar() == 0
    assert row["last_step"] == 90 and row["origin"] == "live" and row["ended_at"] is None
    assert oks == [True, False, True, True]
    eng.dispose()
    # ... and its recording replays with the current code.
    from server.recording import Replays
    rc = S.Recorder(db_url)
    try:
        frame = Replays(rc).frame("old1", 80)
        assert frame["step"] == 80 and frame["actuators"]["port"]["omega_cmd"] == 3.0
    finally:
        rc.close()


def test_a_newer_schema_is_refused(db_url):
    eng = S.open_store(db_url)
    with eng.begin() as conn:
        conn.execute(S.meta.update().values(value="99"))
    eng.dispose()
    with pytest.raises(S.StoreError, match="version 99, newer"):
        S.open_store(db_url)


# ---------------------------------------------------------------------------------------------- durability
def _entry(i: int) -> tuple[bytes, dict]:
    e = {"step": i, "t": i * 0.02, "command": {"type": "joystick", "surge": 0.1, "sway": 0.0, "yaw": 0.0},
         "result": {"ok": True, "value": {}}}
    return orjson.dumps(e), e


def test_an_answer_waits_for_the_commit_of_its_entries(db_url, monkeypatch):
    rc = S.Recorder(db_url)
    gate = threading.Event()
    real = rc._write

    def slow(batch):
        gate.wait(10)
        real(batch)
    monkeypatch.setattr(rc, "_write", slow)

    async def main():
        loop = asyncio.get_running_loop()
        answer = loop.create_future()
        out = rc.durable(answer)
        rc.event("s1", 0, *_entry(0))          # its log entry arrives before its answer (server/host.py)
        answer.set_result({"ok": True})
        await asyncio.sleep(0.3)
        held = not out.done()                  # the writer is held: so is the answer
        gate.set()
        got = await asyncio.wait_for(out, 10)
        with rc.db.connect() as conn:
            n = conn.execute(select(func.count()).select_from(S.events)).scalar()
        return held, got, n
    try:
        held, got, n = asyncio.run(main())
    finally:
        gate.set()
        rc.close()
    assert held, "the answer went out before its entry was committed"
    assert got == {"ok": True} and n == 1


def test_a_failed_write_is_counted_and_the_command_still_answered(db_url, monkeypatch):
    rc = S.Recorder(db_url)

    def broken(batch):
        raise RuntimeError("disk full")
    monkeypatch.setattr(rc, "_write", broken)

    async def main():
        fut = asyncio.get_running_loop().create_future()
        out = rc.durable(fut)
        rc.event("s1", 0, *_entry(0))
        fut.set_result("answer")
        return await asyncio.wait_for(out, 10)
    try:
        assert asyncio.run(main()) == "answer"
        assert rc.errors == 1 and "disk full" in rc.health
    finally:
        rc.close()


def test_group_commit_writes_many_entries_in_few_transactions(db_url):
    rc = S.Recorder(db_url)
    try:
        for i in range(2000):
            rc.event("s1", i, *_entry(i))

        async def main():
            await rc.flush()
        asyncio.run(main())
        with rc.db.connect() as conn:
            steps = conn.execute(select(S.events.c.step).order_by(S.events.c.idx)).scalars().all()
        assert steps == list(range(2000))
        assert rc.commits < 2000 and rc.errors == 0
    finally:
        rc.close()


# ---------------------------------------------------------------------------------------------- replay
def _cmd(c: httpx.Client, sid: str, tok: str, kind: str, body: dict | None = None) -> dict:
    r = c.post(f"/api/sessions/{sid}/commands/{kind}", json=body or {}, headers={"X-Control-Token": tok})
    assert r.status_code == 200, r.text
    return r.json()


def _strip(frame: dict) -> dict:
    frame = dict(frame)
    frame.pop("type", None)
    frame.pop("session", None)
    return frame


def test_replay_matches_the_live_run_at_10_random_times(srv):
    steps_total = 15000                                    # 5 minutes at dt = 0.02 s
    rng = random.Random(7)
    samples = sorted(rng.sample(range(50, steps_total), 10))
    script = {0: [("mode", {"mode": "joystick"}), ("joystick", {"surge": 0.4, "sway": -0.2, "yaw": 0.1})],
              1500: [("joystick", {"surge": 0.0, "sway": 0.0, "yaw": 0.0})],
              2000: [("setpoint", {"north": 0.3, "east": -0.2, "heading_deg": 15.0}),
                     ("mode", {"mode": "auto_position"})],
              5000: [("gains", {"group": "controller", "values": {"omega_x": 0.9}})],
              7000: [("fault", {"target": "port", "mode": "trip", "magnitude": 0.0})],
              9000: [("fault", {"target": "port", "mode": "none", "magnitude": 0.0}),
                     ("fault", {"target": "position", "mode": "jump", "magnitude": 0.2})],
              12000: [("setpoint", {"north": 0.0, "east": 0.0, "heading_deg": 0.0})]}
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        s = c.post("/api/sessions", json={"scenario": "training", "seed": 11}).json()
        sid, tok = s["id"], s["control_token"]
        at = _cmd(c, sid, tok, "pause")["step"]
        live = {}
        marks = sorted(set(samples) | {k for k in script if k >= at} | {steps_total})
        for m in marks:
            while at < m:
                at = _cmd(c, sid, tok, "step", {"n": min(250, m - at)})["step"]
            for kind, body in script.get(m, []):
                _cmd(c, sid, tok, kind, body)
            if m in samples:
                live[m] = c.get(f"/api/sessions/{sid}/state").json()
        assert at == steps_total
        t0 = time.perf_counter()
        order = list(samples)
        rng.shuffle(order)                                 # seeks backwards and forwards
        for m in order:
            r = c.get(f"/api/recordings/{sid}/frame", params={"step": m}, headers={"X-Control-Token": tok})
            assert r.status_code == 200, r.text
            assert _strip(r.json()) == _strip(live[m]), f"step {m} differs from the live run"
        seek = (time.perf_counter() - t0) / len(order)
        info = c.get(f"/api/recordings/{sid}", headers=INSTR).json()
        assert info["checkpoints"] >= steps_total // 1250 - 1 and info["running"]      # every ~1000 steps
        # A played stretch (the replay view's frames) is the same run too.
        r = c.get(f"/api/recordings/{sid}/frames", params={"step": samples[3] - 10, "count": 3, "stride": 5},
                  headers={"X-Control-Token": tok}).json()
        assert [f["step"] for f in r["frames"]] == [samples[3] - 10, samples[3] - 5, samples[3]]
        assert _strip(r["frames"][-1]) == _strip(live[samples[3]])
        # Exported and imported again: a new recording that replays to the same frames.
        exp = c.get(f"/api/recordings/{sid}/export", headers={"X-Control-Token": tok})
        assert exp.status_code == 200 and b"blob" not in exp.content
        imp = c.post("/api/recordings/import", params={"name": "run.json"}, content=exp.content,
                     headers={**INSTR, "Content-Type": "application/json"})
        assert imp.status_code == 201, imp.text
        new = imp.json()["id"]
        assert new != sid and imp.json()["origin"].startswith("import: run.json")
        for m in samples[:2]:                              # (no checkpoints yet: replayed from the seed)
            r = c.get(f"/api/recordings/{new}/frame", params={"step": m}, headers=INSTR).json()
            assert _strip(r) == _strip(live[m])
        # The trainee's token reads its own recording only; nobody without a token reads any.
        assert c.get(f"/api/recordings/{new}", headers={"X-Control-Token": tok}).status_code == 403
        assert c.get(f"/api/recordings/{sid}").status_code == 401
        c.delete(f"/api/sessions/{sid}", headers={"X-Control-Token": tok})
        done = c.get(f"/api/recordings/{sid}", headers=INSTR).json()
        assert not done["running"] and done["end_reason"] == "deleted" and done["last_step"] == steps_total
    print(f"{srv.backend}: mean seek {seek * 1000:.0f} ms")
    assert seek < 2.0


def _count(c: httpx.Client) -> int:
    return int(c.get("/api/recordings", params={"limit": 1}, headers=INSTR).headers["X-Total-Count"])


@pytest.mark.parametrize("body, says", [
    (b"not json at all", "file: not a recording (not JSON"),
    (b'{"format": "something-else", "version": 1}', "file: not a recording of this console"),
    (b'{"format": "dpconsole-recording", "version": 7, "session": {}, "events": [{}]}', "version: recording format"),
    (b'{"format": "dpconsole-recording", "version": 1, "session": {"scenario": "calm"}, "events": [{}]}',
     "session.seed: missing"),
    (b'{"format": "dpconsole-recording", "version": 1, "session": {"scenario": "calm", "seed": 1, "head": '
     b'{"type": "session", "scenario": "calm", "seed": 1}}, "events": [{"step": 0, "t": 0, "command": {"type": '
     b'"session", "scenario": "calm", "seed": 1}, "result": {"ok": true}}, {"step": -3, "t": 0, "command": '
     b'{"type": "mode"}, "result": {}}]}', "events.1: steps must be >= 0"),
    (b'{"format": "dpconsole-recording", "version": 1, "session": {"scenario": "nowhere", "seed": 1, "head": '
     b'{"type": "session", "scenario": "nowhere", "seed": 1}}, "events": [{"step": 0, "t": 0, "command": {"type": '
     b'"session", "scenario": "nowhere", "seed": 1}, "result": {"ok": true}}]}', "does not replay here"),
])
def test_a_corrupt_file_is_refused_and_nothing_changes(srv, body, says):
    with httpx.Client(base_url=srv.url, timeout=30) as c:
        before = _count(c)
        r = c.post("/api/recordings/import", content=body, headers={**INSTR, "Content-Type": "application/json"})
        assert r.status_code == 422, r.text
        assert says in r.json()["detail"]
        assert _count(c) == before
        r = c.post("/api/recordings/import", content=b"{}", headers={"Content-Type": "application/json"})
        assert r.status_code == 401


# ---------------------------------------------------------------------------------------------- debrief
def test_debrief_figures_by_hand(srv):
    """A port thruster trip at step 100 shows as an alarm from t = 101·dt (the first step it is tripped
    after); the trainee's ack at step 150 and first command at step 200 make the reaction times (a change of
    the environment at step 170 is not a reaction)."""
    dt = 0.02
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        s = c.post("/api/sessions", json={"scenario": "calm", "seed": 2, "trainee": "Ada"}).json()
        sid, tok = s["id"], s["control_token"]
        at = _cmd(c, sid, tok, "pause")["step"]
        at = _cmd(c, sid, tok, "step", {"n": 100 - at})["step"]
        _cmd(c, sid, tok, "actuators", {"omega": [5.0, 5.0, 0.0], "delta_deg": [0.0, 0.0]})
        _cmd(c, sid, tok, "fault", {"target": "port", "mode": "trip", "magnitude": 0.0})
        _cmd(c, sid, tok, "step", {"n": 50})
        _cmd(c, sid, tok, "ack", {"key": "trip-port", "text": "Port thruster tripped"})
        _cmd(c, sid, tok, "step", {"n": 20})
        _cmd(c, sid, tok, "environment", {"wind": {"speed": 1.0, "direction_deg": 90.0}})   # not a reaction
        _cmd(c, sid, tok, "step", {"n": 30})
        _cmd(c, sid, tok, "actuators", {"omega": [0.0, 0.0, 0.0], "delta_deg": [0.0, 0.0]})
        _cmd(c, sid, tok, "step", {"n": 100})
        live = c.get(f"/api/sessions/{sid}/state").json()
        d = c.get(f"/api/recordings/{sid}/debrief", headers={"X-Control-Token": tok}).json()
        csv = c.get(f"/api/recordings/{sid}/debrief.csv", headers=INSTR)
    assert d["complete"] and d["last_step"] == 300 and d["duration_s"] == pytest.approx(300 * dt)
    assert sum(d["mode_time_s"].values()) == pytest.approx(300 * dt) and set(d["mode_time_s"]) == {"standby"}
    trip = next(a for a in d["alarms"] if a["key"] == "trip-port")
    assert trip["t_on"] == pytest.approx(101 * dt) and trip["t_off"] is None and trip["severity"] == "alarm"
    assert trip["ack_t"] == pytest.approx(150 * dt)
    assert trip["reaction_s"] == pytest.approx((200 - 101) * dt) and trip["reaction"] == "actuators"
    e = d["energy"]
    assert e["model_J"] == pytest.approx(live["energy"]["total"], rel=1e-12) and e["model_J"] > 0
    assert e["energy_factor"] == 70 ** 4 == 24_010_000 and e["power_factor"] == pytest.approx(70 ** 3.5)
    assert e["full_scale_J"] == pytest.approx(e["model_J"] * 70 ** 4)
    assert d["trainee"] == "Ada" and len(d["trace"]["rows"]) == 300 * dt // 1
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    assert "Port thruster tripped,alarm,2.02" in csv.text


def test_a_growing_debrief_equals_a_fresh_one_and_takes_the_exercise_limits(srv):
    """The debrief of a running session goes on from where it stopped; the figures equal those of the same
    recording debriefed from scratch (its imported copy). An exercise's objectives set the limits."""
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        s = c.post("/api/sessions", json={"exercise": "drift-off", "trainee": "Bo"}).json()
        sid, tok = s["id"], s["control_token"]
        h = {"X-Control-Token": tok}
        at = _cmd(c, sid, tok, "pause")["step"]
        _cmd(c, sid, tok, "step", {"n": 200 - at})
        first = c.get(f"/api/recordings/{sid}/debrief", headers=h).json()
        _cmd(c, sid, tok, "joystick", {"surge": 0.2, "sway": 0.1, "yaw": 0.0})
        _cmd(c, sid, tok, "step", {"n": 150})
        grown = c.get(f"/api/recordings/{sid}/debrief", headers=h).json()
        exp = c.get(f"/api/recordings/{sid}/export", headers=h)
        new = c.post("/api/recordings/import", content=exp.content,
                     headers={**INSTR, "Content-Type": "application/json"}).json()["id"]
        fresh = c.get(f"/api/recordings/{new}/debrief", headers=INSTR).json()
    assert first["last_step"] == 200 and grown["last_step"] == fresh["last_step"] == 350
    assert grown["limits"]["alarm_m"] == 0.5 and grown["limits"]["warn_m"] == 0.25
    assert grown["objectives"] and grown["objectives"][0]["key"] == "radius"
    for k in ("id", "ended_at", "started_at"):
        grown.pop(k)
        fresh.pop(k)
    assert grown == fresh
