"""Kill test of the recording database: a real `python -m server` is SIGKILLed during a burst of commands,
again and again on one data directory. After each restart every acknowledged command (HTTP 200) is in the
database at the step its answer gave, and the recording replays bit for bit: the frame recomputed through
the stored checkpoints equals the live state read before the burst, and equals an independent replay of
the stored log from the seed (server/replay.py).

DP_KILL_RUNS runs (2 here, ~6 s each, the restart dominating; `DP_KILL_RUNS=20` for the full 20, as
docs/benchmarks.md says).
"""
from __future__ import annotations

import os
import random
import threading
import time

import httpx
import orjson
from sqlalchemy import select

from server import store as S
from server.replay import replay
from server.testing import ServerProcess

RUNS = int(os.environ.get("DP_KILL_RUNS", "2"))


def _burst(url: str, sid: str, tok: str, worker: int, acked: list, stop: threading.Event) -> None:
    h = {"X-Control-Token": tok}
    i = 0
    with httpx.Client(base_url=url, timeout=5.0) as c:
        while not stop.is_set():
            i += 1
            u = (worker * 10000 + i) / 1e5           # unique per command: found again in the log by value
            kind, body = [("joystick", {"surge": u, "sway": -u / 2, "yaw": 0.0}),
                          ("setpoint", {"north": u, "east": 0.0, "heading_deg": 0.0}),
                          ("step", {"n": 3}),
                          ("gains", {"group": "controller", "values": {"omega_x": 0.5 + u}})][i % 4]
            try:
                r = c.post(f"/api/sessions/{sid}/commands/{kind}", json=body, headers=h)
            except httpx.HTTPError:
                return                                 # the server is gone
            if r.status_code == 200:
                acked.append((kind, body, r.json()["step"]))


def _matches(kind: str, body: dict, step: int, entry: dict) -> bool:
    c = entry["command"]
    at = step - body["n"] if kind == "step" else step      # a step is logged where it starts, answered where it ends
    return c["type"] == kind and entry["step"] == at and all(c.get(k) == v for k, v in body.items()) \
        and entry["result"].get("ok", True)


def test_sigkill_during_a_burst_loses_no_acknowledged_command(tmp_path):
    data = tmp_path / "data"
    srv = ServerProcess(["--workers", "1", "--no-viser", "--idle-timeout", "0", "--data-dir", str(data)])
    rng = random.Random(3)
    restarts, acks = [], []
    try:
        srv.start()
        for run in range(RUNS):
            c = httpx.Client(base_url=srv.url, timeout=10.0)
            s = c.post("/api/sessions", json={"scenario": "calm", "seed": run + 1}).json()
            sid, tok = s["id"], s["control_token"]
            h = {"X-Control-Token": tok}
            c.post(f"/api/sessions/{sid}/commands/pause", headers=h)
            c.post(f"/api/sessions/{sid}/commands/mode", json={"mode": "joystick"}, headers=h)
            c.post(f"/api/sessions/{sid}/commands/step", json={"n": 40}, headers=h)
            ref = c.get(f"/api/sessions/{sid}/state").json()     # the live state at step ref["step"]
            c.post(f"/api/sessions/{sid}/commands/step", json={"n": 1}, headers=h)
            c.close()
            acked: list = []
            stop = threading.Event()
            threads = [threading.Thread(target=_burst, args=(srv.url, sid, tok, k, acked, stop)) for k in range(3)]
            for t in threads:
                t.start()
            time.sleep(rng.uniform(1.0, 2.0))
            srv.kill()                                  # SIGKILL, mid-burst
            stop.set()
            for t in threads:
                t.join(10)
            t0 = time.perf_counter()
            srv.start()
            restarts.append(time.perf_counter() - t0)
            acks.append(len(acked))
            assert len(acked) >= 3, f"run {run}: only {len(acked)} commands answered before the kill"
            eng = S.open_store(S.database_url(data, None))
            with eng.connect() as conn:
                rows = conn.execute(select(S.events.c.entry).where(S.events.c.session_id == sid)
                                    .order_by(S.events.c.idx)).scalars().all()
                ended = conn.execute(select(S.sessions.c.end_reason).where(S.sessions.c.id == sid)).scalar()
            eng.dispose()
            log = [orjson.loads(r) for r in rows]
            missing = [a for a in acked if not any(_matches(*a, e) for e in log)]
            assert not missing, f"run {run}: {len(missing)} of {len(acked)} acknowledged commands not recorded: " \
                                f"{missing[:3]}"
            assert ended == "the server stopped without ending it"
            with httpx.Client(base_url=srv.url, timeout=60.0) as c2:
                r = c2.get(f"/api/recordings/{sid}/frame", params={"step": ref["step"]}, headers=h)
                assert r.status_code == 200, r.text
                got = r.json()
                last = max(a[2] for a in acked)
                end = c2.get(f"/api/recordings/{sid}/frame", params={"step": last}, headers=h).json()
            for f in (got, ref):
                f.pop("session", None)
                f.pop("type", None)
            assert got == ref, f"run {run}: the replayed frame at step {ref['step']} differs from the live one"
            offline = orjson.loads(orjson.dumps(replay(log, last).snapshot(), option=orjson.OPT_SERIALIZE_NUMPY))
            end.pop("session")
            assert end == offline, f"run {run}: the frame at step {last} differs from a replay from the seed"
    finally:
        srv.stop()
    print(f"{RUNS} kills, {sum(acks)} acknowledged commands checked; restart {sum(restarts) / len(restarts):.2f} s "
          f"mean, {max(restarts):.2f} s max")
