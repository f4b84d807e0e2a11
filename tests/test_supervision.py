"""Worker supervision against the real server: a stopped (SIGSTOP) or killed (SIGKILL) worker is found
within 2 s, killed and replaced, and its sessions come back on the new worker bit for bit (compared
with an undisturbed twin of the same commands on the other worker); no process or session is left
behind. And a SIGTERM ends the server within 5 s, its clients told."""
from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import httpx
import pytest
from websockets.sync.client import connect

from server.host import CHECKPOINT_STEPS
from server.testing import ServerProcess

SERVER_ARGS = ["--workers", "2", "--no-viser", "--scenario", "calm", "--idle-timeout", "0"]
SCRIPT = [("mode", {"mode": "joystick"}), ("joystick", {"surge": 0.4, "sway": -0.2, "yaw": 0.1}),
          ("step", {"n": 120}), ("environment", {"current": {"speed": 0.05, "direction_deg": 30}}),
          ("step", {"n": 80}), ("gains", {"group": "controller", "values": {"omega_x": 0.9}}),
          ("fault", {"target": "heading", "mode": "drift", "magnitude": 0.01}), ("step", {"n": 50})]


def token(s) -> dict:
    return {"X-Control-Token": s["control_token"]}


def cmd(http, s, kind, body) -> dict:
    r = http.post(f"/api/sessions/{s['id']}/commands/{kind}", json=body, headers=token(s))
    assert r.status_code == 200, r.text
    return r.json()


def step_to(http, s, target: int) -> None:
    step = http.get(f"/api/sessions/{s['id']}").json()["step"]
    while step < target:
        step = cmd(http, s, "step", {"n": min(250, target - step)})["step"]
    assert step == target


def pair(http) -> tuple[dict, dict]:
    """Two paused sessions of the same scenario and seed at the same step, one on each worker."""
    made = [http.post("/api/sessions", json={"scenario": "calm", "seed": 9}).json() for _ in range(2)]
    for s in made:
        cmd(http, s, "pause", {})
    workers = [http.get(f"/api/sessions/{s['id']}").json()["worker"] for s in made]
    assert sorted(workers) == [0, 1], workers
    top = max(http.get(f"/api/sessions/{s['id']}").json()["step"] for s in made)
    for s in made:
        step_to(http, s, top)
    return made[0], made[1]


def same_script(http, sessions, script=SCRIPT) -> None:
    for kind, body in script:
        for s in sessions:
            cmd(http, s, kind, body)


def state(http, s) -> dict:
    st = http.get(f"/api/sessions/{s['id']}/state").json()
    st.pop("session")
    return st


def worker_pid(http, index: int) -> int:
    return next(w["pid"] for w in http.get("/api/health").json()["worker_detail"] if w["index"] == index)


def wait_health(http, ok: bool, timeout: float) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        r = http.get("/api/health")
        if (r.status_code == 200) == ok:
            return time.monotonic() - t0
        time.sleep(0.05)
    raise AssertionError(f"health did not become {'ok' if ok else 'degraded'} in {timeout} s: {r.text}")


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"


def no_orphans(http) -> None:
    """Every worker runs exactly the sessions the web process assigned to it (stats arrive once a second)."""
    for _ in range(40):
        ws = http.get("/api/health").json()["worker_detail"]
        if all(w["worker_sessions"] == w["sessions"] for w in ws):
            return
        time.sleep(0.1)
    raise AssertionError(f"a worker runs sessions the server does not know: {ws}")


@pytest.mark.parametrize("sig, past_checkpoint", [(signal.SIGSTOP, True), (signal.SIGKILL, False)])
def test_failed_worker_is_replaced_and_its_sessions_restored_bit_for_bit(srv, http, sig, past_checkpoint):
    victim, twin = pair(http)
    v_worker = http.get(f"/api/sessions/{victim['id']}").json()["worker"]
    same_script(http, (victim, twin))
    if past_checkpoint:       # the restore then starts from a checkpoint and replays the log since
        top = http.get(f"/api/sessions/{victim['id']}").json()["step"] + CHECKPOINT_STEPS + 30
        for s in (victim, twin):
            step_to(http, s, top)
        same_script(http, (victim, twin), [("joystick", {"surge": -0.3, "sway": 0.1, "yaw": 0.0}),
                                           ("step", {"n": 40})])
        kept = [ln for ln in http.get("/metrics").text.splitlines() if ln.startswith("dp_checkpoint_bytes")]
        assert float(kept[0].split()[-1]) > 10_000, kept
    before = http.get(f"/api/sessions/{victim['id']}").json()["step"]
    pid = worker_pid(http, v_worker)
    with connect(f"{srv.ws_url}/ws/sessions/{victim['id']}", open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        os.kill(pid, sig)
        t_kill = time.monotonic()
        detected = wait_health(http, ok=False, timeout=5.0)
        notice = None
        while notice is None:
            m = json.loads(ws.recv(timeout=30))
            if m["type"] == "notice":
                notice = m
            assert m["type"] != "error", m
        restored = time.monotonic() - t_kill
        states = [json.loads(ws.recv(timeout=5)) for _ in range(2)]       # the stream goes on
    assert detected < 2.0, f"detected after {detected:.2f} s"
    assert "recovered after worker failure" in notice["message"] and notice["step"] == before
    assert all(f["type"] == "state" for f in states) and states[-1]["step"] == before
    wait_health(http, ok=True, timeout=30.0)
    assert gone(pid), "the failed worker process is still there"
    assert worker_pid(http, v_worker) != pid
    summary = http.get(f"/api/sessions/{victim['id']}").json()
    assert summary["recoveries"] == 1 and summary["recovering"] is False and summary["paused"] is True
    # Bit for bit: the restored session and its undisturbed twin, now and after more of the same.
    assert state(http, victim) == state(http, twin)
    same_script(http, (victim, twin), [("setpoint", {"north": 0.1, "east": 0.0}), ("step", {"n": 150})])
    assert state(http, victim) == state(http, twin)
    no_orphans(http)
    print(f"{signal.Signals(sig).name}: detected in {detected:.2f} s, restored in {restored:.2f} s")
    for s in (victim, twin):
        http.delete(f"/api/sessions/{s['id']}", headers=token(s))


def test_running_session_goes_on_and_a_create_meanwhile_lands_on_a_healthy_worker(srv, http):
    made = [http.post("/api/sessions", json={"scenario": "calm", "seed": 2}).json() for _ in range(2)]
    on = {http.get(f"/api/sessions/{s['id']}").json()["worker"]: s for s in made}
    victim = on[0]
    t0 = http.get(f"/api/sessions/{victim['id']}/state").json()["t"]
    pid = worker_pid(http, 0)
    os.kill(pid, signal.SIGSTOP)
    try:
        r = http.post("/api/sessions", json={"scenario": "calm", "seed": 3})    # may be given to the stopped one
        assert r.status_code == 201, r.text
        wait_health(http, ok=True, timeout=30.0)
    finally:
        if not gone(pid):
            os.kill(pid, signal.SIGCONT)
    assert gone(pid)
    t1 = http.get(f"/api/sessions/{victim['id']}/state").json()["t"]
    time.sleep(0.5)
    t2 = http.get(f"/api/sessions/{victim['id']}/state").json()["t"]
    assert t1 >= t0 and t2 - t1 == pytest.approx(0.5, abs=0.2)      # running in real time again
    no_orphans(http)
    for s in [*made, r.json()]:
        http.delete(f"/api/sessions/{s['id']}", headers=token(s))


def test_sigterm_tells_clients_and_exits_within_5_s():
    srv = ServerProcess(["--workers", "1", "--no-viser"]).start()
    try:
        s = httpx.post(srv.url + "/api/sessions", json={"scenario": "calm"}).json()
        workers = [w["pid"] for w in httpx.get(srv.url + "/api/health").json()["worker_detail"]]
        with connect(f"{srv.ws_url}/ws/sessions/{s['id']}", open_timeout=10) as ws:
            json.loads(ws.recv(timeout=5))
            t0 = time.monotonic()
            srv.proc.send_signal(signal.SIGTERM)
            told = None
            try:
                while told is None:
                    m = json.loads(ws.recv(timeout=5))
                    told = m if m["type"] == "notice" else None
            except Exception as err:          # the close after the notice
                raise AssertionError(f"no shutdown notice: {err}") from err
            rc = srv.proc.wait(10)
            took = time.monotonic() - t0
    finally:
        srv.stop()
    assert told["event"] == "shutdown"
    assert rc == 0 and took < 5.0, (rc, took)
    assert "Traceback" not in srv.log()
    assert all(gone(pid) for pid in workers), "a worker process outlived the server"
