"""The 3D view: a client speaking viser's own protocol connects and receives the hull and its pose.

viser's wire format (viser/infra/_infra.py): each server message is
[8 B msgpack size][8 B zstd size][zstd(msgpack {"messages": [...]})][binary buffers]; a client
counts as connected once it has sent its first ViewerCameraMessage (msgpack, with "type").
"""
from __future__ import annotations

import json
import time

import httpx
import msgspec
import numpy as np
import pytest
import viser
import zstandard
from websockets.sync.client import connect

CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [-2.0, -1.0, -1.0], "fov": 1.0,
          "near": 0.01, "far": 100.0, "image_height": 180, "image_width": 320, "look_at": [0.0, 0.0, 0.0],
          "up_direction": [0.0, 0.0, -1.0]}


def decode(raw: bytes) -> tuple[list[dict], bytes]:
    n_inner = int.from_bytes(raw[:8], "little")
    n_comp = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + n_comp], max_output_size=n_inner)
    return msgspec.msgpack.decode(inner)["messages"], raw


def binary(raw: bytes, placeholder: dict, lengths: list[int]) -> np.ndarray:
    """A numpy array sent as a raw binary buffer after the msgpack payload (8-byte aligned)."""
    n_comp = int.from_bytes(raw[8:16], "little")
    off = 16 + n_comp
    for i, n in enumerate(lengths):
        off += (8 - off % 8) % 8
        if i == placeholder["__binary_index"]:
            return np.frombuffer(raw[off:off + n], dtype=np.dtype(placeholder["dtype"]))
        off += n
    raise KeyError(placeholder)


SERVER_ARGS = ["--workers", "1", "--scenario", "current"]     # with the 3D view (on a free port)


def test_viser_client_receives_the_hull_and_its_pose(srv):
    http = httpx.Client(base_url=srv.url, timeout=10.0)
    s = http.post("/api/sessions", json={"scenario": "current", "seed": 2}).json()
    info = http.get("/api/viser").json()
    assert info["url"].endswith(f":{info['port']}/") and info["port"] > 0
    # The real port serves viser's bundled client page.
    page = httpx.get(f"http://127.0.0.1:{info['port']}/", timeout=10.0)
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    hull, env_map, poses, quats = None, None, [], []
    with connect(f"{srv.ws_url}/ws/sessions/{s['id']}", open_timeout=10, max_queue=None) as console, \
            connect(f"ws://127.0.0.1:{info['port']}", subprotocols=[f"viser-v{viser.__version__}"],
                    max_size=None, open_timeout=10) as vs:
        json.loads(console.recv(timeout=5))                 # the console watches this session
        vs.send(msgspec.msgpack.encode(CAMERA))
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            try:
                msgs, raw = decode(vs.recv(timeout=1.0))
            except TimeoutError:
                continue
            lengths = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(
                raw[16:16 + int.from_bytes(raw[8:16], "little")],
                max_output_size=int.from_bytes(raw[:8], "little")))["binaryBufferLengths"]
            for m in msgs:
                if m["type"] == "MeshMessage" and m["name"] == "/vessel/hull":
                    hull = binary(raw, m["props"]["vertices"], lengths).reshape(-1, 3)
                elif m["type"] == "EnvironmentMapMessage":
                    env_map = m
                elif m["type"] == "SetPositionMessage" and m["name"] == "/world":
                    poses.append(m["position"])          # the view is vessel-centred: world at −(N, E)
                elif m["type"] == "SetOrientationMessage" and m["name"] == "/vessel":
                    quats.append(m["wxyz"])
        state = http.get(f"/api/sessions/{s['id']}/state").json()
    assert http.get("/api/viser").json()["session"] == s["id"]
    # The hull mesh has Cybership II's main dimensions (L 1.255 m, B 0.29 m, T 0.11 m; z down).
    assert hull is not None
    assert np.ptp(hull[:, 0]) == pytest.approx(1.255, abs=1e-4)
    assert np.ptp(hull[:, 1]) == pytest.approx(0.29, abs=1e-4)
    assert hull[:, 2].max() == pytest.approx(0.11, abs=1e-4)
    assert env_map is not None and "hdri_data" in env_map and env_map["hdri_data"] is None   # off by default
    # The pose follows the session: many updates, moving with the current, ending where the state is.
    live = [p for p in poses if p != [0.0, 0.0, 0.0]]
    assert len(live) >= 30, len(live)
    assert [-x for x in live[-1][:2]] == pytest.approx(state["eta"][:2], abs=0.02)
    assert np.linalg.norm(np.array(live[-1]) - np.array(live[0])) > 0.0
    w, x, y, z = quats[-1]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert yaw == pytest.approx(state["eta"][2], abs=0.01)
    http.close()


def viser_client(port: int):
    vs = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                 open_timeout=10)
    vs.send(msgspec.msgpack.encode(CAMERA))       # counts as connected from its first camera report
    return vs


def world_poses(vs, seconds: float) -> list:
    """The /world positions (the pose updates) a viser client receives within `seconds`."""
    out = []
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        try:
            msgs, _ = decode(vs.recv(timeout=left))
        except TimeoutError:
            break
        out += [m["position"] for m in msgs if m["type"] == "SetPositionMessage" and m["name"] == "/world"]
    return out


def test_closing_one_of_two_3d_views_leaves_the_other_moving(srv):
    http = httpx.Client(base_url=srv.url, timeout=10.0)
    s = http.post("/api/sessions", json={"scenario": "current", "seed": 3}).json()
    port = http.get("/api/viser").json()["port"]
    with connect(f"{srv.ws_url}/ws/sessions/{s['id']}", open_timeout=10, max_queue=None) as console, \
            viser_client(port) as a, viser_client(port) as b:
        json.loads(console.recv(timeout=5))
        assert world_poses(a, 1.0) and world_poses(b, 0.2)
        assert http.get("/api/viser").json()["clients"] == 2
        a.close()
        time.sleep(0.5)
        world_poses(b, 0.2)                           # what was queued before the close
        assert http.get("/api/viser").json()["clients"] == 1
        after = world_poses(b, 1.5)
    assert len(after) >= 20, f"the remaining 3D view froze: {len(after)} pose updates in 1.5 s"
    http.delete(f"/api/sessions/{s['id']}", headers={"X-Control-Token": s["control_token"]})
    http.close()


def test_two_3d_views_on_two_sessions_each_show_their_own_vessel(srv):
    """A console names its session in the websocket path (?websocket=ws://HOST:PORT/s/<id>): each viser
    client gets its own scene, posed by its own session."""
    http = httpx.Client(base_url=srv.url, timeout=10.0)
    a = http.post("/api/sessions", json={"scenario": "current", "seed": 4}).json()
    b = http.post("/api/sessions", json={"scenario": "current", "seed": 5}).json()
    # B runs at 4x with its setpoint 1.5 m north: its pose differs from A's by far more than the lag of a view.
    hb = {"X-Control-Token": b["control_token"]}
    http.post(f"/api/sessions/{b['id']}/commands/speed", json={"factor": 4.0}, headers=hb)
    assert http.post(f"/api/sessions/{b['id']}/commands/setpoint", json={"north": 1.5, "east": 0.0},
                     headers=hb).status_code == 200
    port = http.get("/api/viser").json()["port"]
    time.sleep(4.0)

    def client(sid):
        vs = connect(f"ws://127.0.0.1:{port}/s/{sid}", subprotocols=[f"viser-v{viser.__version__}"],
                     max_size=None, open_timeout=10)
        vs.send(msgspec.msgpack.encode(CAMERA))
        return vs

    with client(a["id"]) as va, client(b["id"]) as vb:
        pa, pb = world_poses(va, 1.5), world_poses(vb, 1.5)
        views = http.get("/api/viser").json()["views"]
        sa = http.get(f"/api/sessions/{a['id']}/state").json()
        sb = http.get(f"/api/sessions/{b['id']}/state").json()
    assert sorted(views.values()) == sorted([a["id"], b["id"]])
    assert len(pa) >= 20 and len(pb) >= 20
    assert [-x for x in pa[-1][:2]] == pytest.approx(sa["eta"][:2], abs=0.05)
    assert [-x for x in pb[-1][:2]] == pytest.approx(sb["eta"][:2], abs=0.1)
    assert np.hypot(*(np.array(pa[-1][:2]) - np.array(pb[-1][:2]))) > 0.5     # two vessels, two poses
    for s in (a, b):
        http.delete(f"/api/sessions/{s['id']}", headers={"X-Control-Token": s["control_token"]})
    http.close()
