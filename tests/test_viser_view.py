"""The 3D view: a client speaking viser's own protocol connects and receives the hull and its pose.

viser's wire format (viser/infra/_infra.py): each server message is
[8 B msgpack size][8 B zstd size][zstd(msgpack {"messages": [...]})][binary buffers]; a client
counts as connected once it has sent its first ViewerCameraMessage (msgpack, with "type").
"""
from __future__ import annotations

import json
import math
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


# ---------------------------------------------------------------------- the scene per vessel (no server)
class Node:
    """A scene node as a fake scene records it: its kind, name and the arguments it was made with."""
    def __init__(self, kind, name, **kw):
        self.kind, self.name = kind, name
        self.__dict__.update(kw)


class FakeScene:
    """Stands in for viser's client.scene: records every node added (add_frame, add_mesh_simple, ...)."""
    def __init__(self):
        self.nodes, self.resets = {}, 0

    def __getattr__(self, attr):
        if not attr.startswith("add_"):
            raise AttributeError(attr)

        def add(name, *args, **kw):
            node = self.nodes[name] = Node(attr[4:], name, args=args, **kw)
            return node
        return add

    def reset(self):
        self.nodes.clear()
        self.resets += 1


def built(vessel: str):
    from server.hull import geometry
    from server.viewer import ClientScene, build_scene
    from sim.config import load_vessel
    v = load_vessel(vessel)
    sc, cs = FakeScene(), ClientScene(1, None)
    build_scene(sc, geometry(v), cs)
    return v, sc, cs


@pytest.mark.parametrize("name", ["cybership2", "supply"])
def test_the_scene_is_the_vessel_files_hull_and_thrusters(name):
    v, sc, cs = built(name)
    units = [n for n in sc.nodes if n.startswith("/vessel/thrusters/") and n.count("/") == 3]
    assert units == [f"/vessel/thrusters/{t.name}" for t in v.thrusters]          # one node per thruster
    for t in v.thrusters:
        assert sc.nodes[f"/vessel/thrusters/{t.name}"].position == (t.position[0], t.position[1], 0.0)
    hull = sc.nodes["/vessel/hull"].args[0]
    assert np.ptp(hull[:, 0]) == pytest.approx(v.hull.length, rel=0.01)
    assert np.ptp(hull[:, 1]) == pytest.approx(v.hull.beam, rel=0.01)
    assert hull[:, 2].max() == pytest.approx(v.hull.draft, rel=0.01)              # keel at T (z down)
    assert hull[:, 2].min() == pytest.approx(-0.07 / 0.11 * v.hull.draft, rel=0.01)   # deck: 0.64 T above
    by_type = {k: [t.name for t in v.thrusters if t.type == k] for k in ("propeller", "tunnel", "azimuth")}
    assert sorted(cs.rudders) == sorted(t.name for t in v.thrusters if getattr(t, "rudder", None) is not None)
    assert sorted(cs.pods) == sorted(by_type["azimuth"])
    assert all(f"/vessel/thrusters/{n}/tube" in sc.nodes for n in by_type["tunnel"])
    assert all(f"/vessel/thrusters/{n}/prop" in sc.nodes for n in by_type["propeller"])
    assert sc.nodes["/vessel/forces"].args[0].shape == (len(v.thrusters), 2, 3)
    # Grid and camera scale with the length: Cybership II's 0.25 m cells, the supply vessel's 20 m.
    assert sc.nodes["/world/grid"].cell_size == {"cybership2": 0.25, "supply": 20.0}[name]


def test_a_frame_poses_the_hull_rudders_pods_and_arrows():
    from server.viewer import ARROW_PER_LENGTH, pose_scene
    v, sc, cs = built("supply")
    cap = {t.name: t.k_tp * t.omega_max ** 2 for t in v.thrusters}
    acts = {t.name: {"force": [0.0, 0.0]} for t in v.thrusters}
    acts["port_main"].update(delta=0.2)
    acts["azimuth"].update(alpha=math.pi / 2, force=[0.0, cap["azimuth"]])        # full thrust to starboard
    acts["bow_1"].update(force=[0.0, -cap["bow_1"] / 2])                          # half thrust to port
    frame = {"eta": [10.0, 5.0, 0.0], "attitude": {"heave": 0.3, "roll": 0.1, "pitch": 0.0}, "actuators": acts,
             "mode": "standby", "environment": {"waves": {"elevation": 0.5}}}
    pose_scene(cs, frame)
    assert cs.vessel_frame.wxyz == pytest.approx((math.cos(0.05), math.sin(0.05), 0.0, 0.0), abs=1e-12)  # roll 0.1
    assert cs.vessel_frame.position == (0.0, 0.0, 0.3) and cs.world.position == (-10.0, -5.0, 0.0)
    assert cs.rudders["port_main"].wxyz == pytest.approx((math.cos(0.1), 0.0, 0.0, math.sin(0.1)))   # δ about z
    assert cs.rudders["stbd_main"].wxyz == pytest.approx((1.0, 0.0, 0.0, 0.0))
    assert cs.pods["azimuth"].wxyz == pytest.approx((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))
    pts = cs.arrows.points
    names = [t.name for t in v.thrusters]
    full = ARROW_PER_LENGTH * v.hull.length          # 23 m at a thruster's full thrust on the 82.8 m hull
    assert pts[names.index("azimuth"), 1] - pts[names.index("azimuth"), 0] == pytest.approx([0, full, 0], abs=1e-3)
    assert pts[names.index("bow_1"), 1] - pts[names.index("bow_1"), 0] == pytest.approx([0, -full / 2, 0], abs=1e-3)
    assert cs.sea.position == (0.0, 0.0, -0.5) and cs.setpoint.visible is False


def test_a_scene_is_rebuilt_when_its_session_runs_another_vessel():
    import contextlib
    import types

    from server.viewer import CAMERA, ClientScene, HullView
    view = HullView.__new__(HullView)          # its scene logic, without a viser server
    view._geoms, view._lock, view.updates, view.default_vessel = {}, __import__("threading").Lock(), 0, "cybership2"
    frame = {"eta": [1.0, 2.0, 0.3], "attitude": {"heave": 0.0, "roll": 0.0, "pitch": 0.0}, "actuators": {},
             "mode": "standby"}
    rec = types.SimpleNamespace(scenario="supply-calm", latest=json.dumps(frame))
    view.engine = types.SimpleNamespace(sessions={"ab12": rec}, viewer_session=None)
    client = types.SimpleNamespace(scene=FakeScene(), camera=types.SimpleNamespace(), client_id=7,
                                   atomic=contextlib.nullcontext)
    cs = ClientScene(7, "ab12")
    view._build_client(client, cs, "cybership2")
    view._scenes = {7: (cs, client)}
    assert cs.vessel == "cybership2" and not hasattr(client.camera, "position")   # the shared start pose
    view.tick()
    assert cs.vessel == "supply" and cs.builds == 2 and client.scene.resets == 1
    assert "/vessel/thrusters/azimuth" in client.scene.nodes and "/vessel/thrusters/bow" not in client.scene.nodes
    assert client.camera.position == pytest.approx(tuple(c * 82.8 for c in CAMERA))
    assert cs.pose == (1.0, 2.0, 0.3) and view.updates == 1
    view.tick()                                  # the same frame: nothing to do
    assert view.updates == 1 and cs.builds == 2


def test_a_tunnel_tube_ends_on_the_hull_surface():
    from server.hull import breadth_at, hull_mesh
    verts, _ = hull_mesh(82.8, 19.2, 6.0, 3.8, n_x=41)
    m = len(verts[:-2]) // 41
    section = verts[20 * m:21 * m]                          # s = 0.5, midships
    below = section[section[:, 2] > 0.0]
    assert len(below) > 5
    for _x, y, z in below:
        assert abs(y) == pytest.approx(breadth_at(0.5, float(z), 19.2, 6.0), abs=1e-3)
    assert breadth_at(0.5, 0.0, 19.2, 6.0) == pytest.approx(9.6) and breadth_at(0.5, 6.0, 19.2, 6.0) == 0.0
