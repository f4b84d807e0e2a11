"""Twin (A/B) sessions and the thesis run through the real server: one clock for both runs,
commands to both, the ratio in the frames against the CSV export's energy log, replay of a twin's
event log, the thesis run in the background with numbers equal to the CLI's."""
from __future__ import annotations

import csv
import io
import json
import time

import numpy as np
import pytest
from websockets.sync.client import connect

from server.replay import replay  # noqa: E402
from sim.experiments import rudder_step as rs  # noqa: E402

TWIN = {"a": {"allocation": "pinv"}, "b": {"allocation": "rudder", "alpha_max_deg": 32}}


SERVER_ARGS = ["--workers", "1", "--no-viser", "--scenario", "calm"]


def new_twin(http, scenario="training", seed=4, twin=TWIN) -> dict:
    r = http.post("/api/sessions", json={"scenario": scenario, "seed": seed, "twin": twin})
    assert r.status_code == 201, r.text
    return r.json()


def token(s) -> dict:
    return {"X-Control-Token": s["control_token"]}


def command(http, s, kind, body, status=200):
    r = http.post(f"/api/sessions/{s['id']}/commands/{kind}", json=body,
                  headers={"X-Control-Token": s["control_token"]})
    assert r.status_code == status, r.text
    return r.json()


def auto_position(http, s) -> None:
    for _ in range(60):
        r = http.post(f"/api/sessions/{s['id']}/commands/mode", json={"mode": "auto_position"},
                      headers={"X-Control-Token": s["control_token"]})
        if r.status_code == 200:
            return
        assert r.status_code == 409, r.text          # no observer fix yet
        time.sleep(0.1)
    raise AssertionError("auto_position never accepted")


def test_twin_spec_is_validated(http):
    twin = {"a": {"allocation": "rudder", "alpha_max_deg": 60}, "b": {"allocation": "pinv"}}
    r = http.post("/api/sessions", json={"scenario": "calm", "twin": twin})
    assert r.status_code == 422 and r.json()["detail"].startswith("twin.a.alpha_max_deg")
    assert "[0, 45] deg" in r.json()["detail"]
    r = http.post("/api/sessions", json={"scenario": "calm", "twin": {"a": {"allocation": "pinv"}}})
    assert r.status_code == 422 and "twin.b" in r.json()["detail"]


def test_sway_step_twin_one_clock_same_sea_and_ratio_from_the_log(srv, http):
    s = new_twin(http)
    auto_position(http, s)
    command(http, s, "setpoint", {"north": 0.0, "east": 0.3, "heading_deg": 0})
    with connect(f"{srv.ws_url}/ws/sessions/{s['id']}?rate=20", open_timeout=10) as ws:
        frames = []
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            m = json.loads(ws.recv(timeout=5))
            if m["type"] == "state":
                frames.append(m)
    assert len(frames) > 10
    for f in frames:      # every frame: both runs at the same time, under the same waves, current, wind
        assert f["t"] == f["b"]["t"] and f["step"] == f["b"]["step"] and f["twin"]["lockstep"]
        assert f["environment"] == f["b"]["environment"]
    assert len({f["environment"]["waves"]["elevation"] for f in frames}) > 5     # a moving sea
    # an allocation change would end the comparison: refused, naming the field
    r = command(http, s, "allocation", {"method": "qp"}, status=409)
    assert r["detail"].startswith("allocation:")
    command(http, s, "pause", {})
    state = http.get(f"/api/sessions/{s['id']}/state").json()
    text = http.get(f"/api/sessions/{s['id']}/twin.csv", params={"every": 0}).text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert float(rows[-1]["t_s"]) == state["t"]                  # every step up to the paused instant
    t = np.array([float(r["t_s"]) for r in rows])
    assert np.allclose(np.diff(t), 0.02)
    e = {}
    for run in ("a", "b"):
        p = sum(np.array([float(r[f"{run}_power_{n}_W"]) for r in rows]) for n in ("port", "starboard", "bow"))
        e[run] = float(np.trapezoid(p, t))
        assert float(rows[-1][f"{run}_energy_total_J"]) == pytest.approx(e[run], rel=1e-12)
    shown = state["twin"]["ratio"]["total"]
    assert shown == pytest.approx(e["b"] / e["a"], rel=1e-12)
    assert float(rows[-1]["ratio_energy_total_b_over_a"]) == shown
    assert shown < 0.6                                           # the rudders save energy in the step
    png = http.get(f"/api/sessions/{s['id']}/twin.png")
    assert png.headers["content-type"] == "image/png" and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert "attachment" in png.headers["content-disposition"]
    # the event log replays the twin bit for bit from the seed
    events = http.get(f"/api/sessions/{s['id']}/events", headers=token(s)).json()
    assert events[0]["command"]["twin"]["b"] == {"allocation": "rudder", "alpha_max_deg": 32.0}
    again = json.loads(json.dumps(replay(events, until_step=state["step"]).snapshot()))
    for k in ("type", "session"):
        state.pop(k)
    assert again == state
    listed = {x["id"]: x for x in http.get("/api/sessions").json()}
    assert listed[s["id"]]["twin"]["a"]["allocation"] == "pinv"
    http.delete(f"/api/sessions/{s['id']}", headers={"X-Control-Token": s["control_token"]})


def test_plain_session_has_no_twin_export(http):
    r = http.post("/api/sessions", json={"scenario": "calm"})
    s = r.json()
    r = http.get(f"/api/sessions/{s['id']}/twin.csv")
    assert r.status_code == 409 and "not a twin" in r.json()["detail"]
    http.delete(f"/api/sessions/{s['id']}", headers={"X-Control-Token": s["control_token"]})


def test_thesis_run_in_the_background_equals_the_cli(srv, http, tmp_path):
    # Shortened (8 s, α_max 0 and 32; the full run is bench/thesis_run.py), with a session running meanwhile.
    s = new_twin(http, "calm", 1)
    t0_sim = http.get(f"/api/sessions/{s['id']}").json()["t"]
    t0 = time.monotonic()
    r = http.post("/api/thesis-run", json={"alpha_max": [0, 32], "duration": 8})
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["command"] == "python -m sim.experiments.rudder_step --alpha-max 0 32 --seed 1 --duration 8"
    assert http.post("/api/thesis-run", json={"alpha_max": [0, 32], "duration": 8}).json()["id"] == job["id"]
    busy = http.post("/api/thesis-run", json={"alpha_max": [0, 10], "duration": 8})
    assert busy.status_code == 409
    seen, worst = [], 0.0
    while True:
        q0 = time.monotonic()
        st = http.get(f"/api/thesis-run/{job['id']}").json()
        worst = max(worst, time.monotonic() - q0)
        seen.append(st["progress"])
        if st["status"] != "running":
            break
        time.sleep(0.1)
    wall = time.monotonic() - t0
    assert st["status"] == "done", st
    assert seen == sorted(seen) and any(0 < p < 1 for p in seen)
    assert worst < 1.0                                             # the event loop kept answering
    t1_sim = http.get(f"/api/sessions/{s['id']}").json()["t"]
    assert t1_sim - t0_sim > 0.8 * wall                           # ... and the session kept real time
    out = tmp_path / "cli.json"
    rs.main(["--alpha-max", "0", "32", "--duration", "8", "--json", str(out)])
    assert http.get(f"/api/thesis-run/{job['id']}/result.json").json() == json.loads(out.read_text())
    assert st["result"]["ratios_to_alpha0"] == json.loads(out.read_text())["ratios_to_alpha0"]
    assert http.get(f"/api/thesis-run/{job['id']}/plot.png").content[:4] == b"\x89PNG"
    data = http.get(f"/api/thesis-run/{job['id']}/data.csv").text.split("\n")
    assert data[0].startswith("t_s,a0_omega_port_rev_s") and "a32_power_norm_bow" in data[0]
    assert len(data) - 2 == 8 / 0.02 + 1
    bad = http.post("/api/thesis-run", json={"alpha_max": [0, 50]})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("alpha_max.1")
    assert http.get("/api/thesis-run/nope").status_code == 404
    http.delete(f"/api/sessions/{s['id']}", headers={"X-Control-Token": s["control_token"]})
