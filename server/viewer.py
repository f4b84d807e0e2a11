"""The 3D hull view: a viser server in this process, on its own port; each browser sees its own session.

Every viser client gets its own scene (viser's client-scoped handles, `client.scene`), showing the session
its console named: the console loads the view with `?websocket=ws://HOST:PORT/s/<session>`, viser's client
opens its websocket on that path, and the path of the connection's handshake request says the session (a
client on any other path follows the session a console opened last, as before). So two trainees on two
sessions each see their own vessel.

The scene is in NED (viser's up direction is −z) and drawn for the session's own vessel file (server/hull.py
`geometry`): the hull from its L, B, T, each of its `[[thrusters]]` by type (a main propeller's disc and its
rudder turning with δ, a tunnel as a tube across the hull, an azimuth's pod turning with α), an arrow per
thruster for its force (full length at its own capacity k_Tp ω_max²), the setpoint and the sea surface; the
camera, grid and sea scale with the vessel's length. A session of another vessel than the one a scene shows
rebuilds that scene. The view is vessel-centred: the hull stays above the origin and the world (grid,
setpoint) moves by −(N, E) under it; heave, roll and pitch are the plant's own (the frame's `attitude`). A
thread updates the poses at up to 50 Hz from the latest state frame of each client's session, and only while
a viser client is connected. The environment map is off by default: it stalls software WebGL for seconds.
"""
from __future__ import annotations

import json
import logging
import math
import re
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from server.hull import VesselGeometry, geometry, hull_mesh, quat_from_euler, vessel_pose
from sim.config import ConfigError, catalog, load_vessel

log = logging.getLogger("server.viewer")
RATE_HZ = 50.0
ARROW_PER_LENGTH = 0.35 / 1.255   # arrow length at a thruster's full thrust, per unit of vessel length
SESSION_PATH = re.compile(r"^/s/([0-9a-f]{1,32})/?(?:\?.*)?$")
ARROW_COLOURS = [(220, 40, 40), (40, 170, 60), (240, 200, 30), (40, 120, 220), (200, 80, 200), (60, 200, 200)]
CAMERA = (-1.04, -0.80, -0.60)    # camera start per unit of vessel length: behind, to port and above the hull


@dataclass
class ClientScene:
    """One viser client's own scene and the session it shows (None: the session a console opened last)."""
    client_id: int
    session: str | None
    vessel: str | None = None        # the vessel file the scene is built for
    geom: VesselGeometry | None = None
    world: object = None
    vessel_frame: object = None
    sea: object = None
    units: dict = field(default_factory=dict)     # thruster name -> its frame on the hull
    rudders: dict = field(default_factory=dict)   # thruster name -> its rudder stock (turns with δ)
    pods: dict = field(default_factory=dict)      # thruster name -> its azimuth pod (turns with α)
    arrows: object = None
    setpoint: object = None
    last_frame: str | None = None
    updates: int = 0
    builds: int = 0
    pose: tuple | None = None        # (N, E, ψ) of the frame shown last


def nice_step(x: float) -> float:
    """The 1-2-2.5-5 step nearest to x (in ratio): grid cells that read as round numbers at any scale."""
    e = math.floor(math.log10(x))
    steps = [m * 10.0 ** k for k in (e - 1, e, e + 1) for m in (1.0, 2.0, 2.5, 5.0)]
    return min(steps, key=lambda s: abs(math.log(s / x)))


def build_scene(sc, g: VesselGeometry, cs: ClientScene) -> None:
    """One vessel's hull, world and arrows on a scene handle (a viser client's `client.scene`)."""
    k, d_len = g.k, g.length
    # Vessel-centred: the hull stays above the origin (camera controls keep working) and the world
    # (grid, setpoint) is shifted by −(N, E), so the grid lines show the motion.
    cs.world = sc.add_frame("/world", show_axes=False)
    cell = nice_step(d_len / 5.0)
    sc.add_grid("/world/grid", width=32.0 * d_len, height=32.0 * d_len, plane="xy", cell_size=cell,
                section_size=4.0 * cell, infinite_grid=True, cell_color=(170, 190, 210), section_color=(110, 140, 170),
                position=(0.0, 0.0, -0.0016 * d_len))   # just above the water (z down)
    r = 8.0 * d_len
    sea_v = np.array([[-r, -r, 0], [r, -r, 0], [r, r, 0], [-r, r, 0]], dtype=np.float32)
    cs.sea = sc.add_mesh_simple("/sea", sea_v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32),
                                color=(40, 110, 170), opacity=0.45, side="double", cast_shadow=False)
    cs.vessel_frame = sc.add_frame("/vessel", show_axes=False)
    verts, faces = hull_mesh(g.length, g.beam, g.draft, g.freeboard)
    sc.add_mesh_simple("/vessel/hull", verts, faces, color=(225, 120, 40), side="double")
    cs.units, cs.rudders, cs.pods = {}, {}, {}
    for u in g.units:
        base = f"/vessel/thrusters/{u.name}"
        d = u.diameter
        cs.units[u.name] = sc.add_frame(base, show_axes=False, position=(u.x, u.y, 0.0))
        if u.type == "propeller":       # a disc along x; the rudder a plate behind it, turning about its stock
            sc.add_cylinder(f"{base}/prop", radius=d / 2, height=0.133 * d, color=(200, 190, 60),
                            wxyz=quat_from_euler(0.0, math.pi / 2, 0.0), position=(0.0, 0.0, u.depth))
            if u.rudder:
                stock = sc.add_frame(f"{base}/rudder", show_axes=False, position=(-0.583 * d, 0.0, u.depth))
                sc.add_box(f"{base}/rudder/blade", color=(60, 60, 70), dimensions=(0.75 * d, 0.0667 * d, 1.167 * d),
                           position=(-0.375 * d, 0.0, 0.0))
                cs.rudders[u.name] = stock
        elif u.type == "tunnel":        # a tube across the hull along its direction of thrust
            sc.add_cylinder(f"{base}/tube", radius=d / 2, height=u.tube, color=(90, 90, 100),
                            wxyz=quat_from_euler(math.pi / 2, 0.0, u.direction - math.pi / 2),
                            position=(0.0, 0.0, u.depth))
        else:                           # an azimuth: a strut below the keel, the ducted pod turning with α
            pod = sc.add_frame(f"{base}/pod", show_axes=False, position=(0.0, 0.0, u.depth + 0.55 * d))
            sc.add_cylinder(f"{base}/pod/strut", radius=0.12 * d, height=0.55 * d, color=(90, 90, 100),
                            position=(0.0, 0.0, -0.275 * d))
            sc.add_cylinder(f"{base}/pod/duct", radius=0.55 * d, height=0.5 * d, color=(200, 190, 60),
                            wxyz=quat_from_euler(0.0, math.pi / 2, 0.0))
            sc.add_box(f"{base}/pod/housing", color=(60, 60, 70), dimensions=(0.8 * d, 0.3 * d, 0.3 * d),
                       position=(-0.1 * d, 0.0, 0.0))
            cs.pods[u.name] = pod
    n = len(g.units)
    colours = np.array([ARROW_COLOURS[i % len(ARROW_COLOURS)] for i in range(n)], dtype=np.uint8)
    cs.arrows = sc.add_arrows("/vessel/forces", arrow_points(g, np.zeros((n, 2))), colors=colours,
                              shaft_radius=0.006 * k, head_radius=0.015 * k, head_length=0.04 * k)
    cs.setpoint = sc.add_frame("/world/setpoint", axes_length=0.2 * d_len, axes_radius=0.0048 * d_len, visible=False)
    sc.add_label("/vessel/label", g.name, position=(0.0, 0.0, -0.2 * d_len))
    cs.geom = g
    cs.builds += 1


def arrow_points(g: VesselGeometry, forces: np.ndarray) -> np.ndarray:
    """Arrows from above each thruster (just over the deck) along its body force (Fx, Fy), length ∝ force /
    its capacity."""
    f = np.asarray(forces, dtype=float).reshape(len(g.units), 2)
    cap = np.array([u.capacity for u in g.units])
    origins = np.array([[u.x, u.y, -(g.freeboard + 0.016 * g.length)] for u in g.units])
    d = np.zeros((len(g.units), 3))
    d[:, :2] = f / cap[:, None] * ARROW_PER_LENGTH * g.length
    # A zero-length arrow renders as a point artefact: keep a tiny stub.
    d[np.linalg.norm(d, axis=1) < 1e-4 * g.k, 0] = 1e-4 * g.k
    return np.stack([origins, origins + d], axis=1).astype(np.float32)


def pose_scene(cs: ClientScene, frame: dict) -> None:
    """Move a built scene to one state frame (the caller batches it: viser's `client.atomic()`)."""
    g = cs.geom
    pos, q = vessel_pose(frame)
    acts = frame.get("actuators") or {}
    forces = np.array([acts.get(u.name, {}).get("force", (0.0, 0.0)) for u in g.units], dtype=float)
    waves = frame.get("environment", {}).get("waves", {})
    gnc = frame.get("gnc") or {}
    sp = gnc.get("setpoint")
    cs.world.position = (-pos[0], -pos[1], 0.0)
    cs.vessel_frame.position = (0.0, 0.0, pos[2])
    cs.vessel_frame.wxyz = q
    for name, stock in cs.rudders.items():
        stock.wxyz = quat_from_euler(0.0, 0.0, acts.get(name, {}).get("delta", 0.0))
    for name, pod in cs.pods.items():
        pod.wxyz = quat_from_euler(0.0, 0.0, acts.get(name, {}).get("alpha", 0.0))
    cs.arrows.points = arrow_points(g, forces)
    cs.sea.position = (0.0, 0.0, -float(waves.get("elevation", 0.0)))
    if sp is not None and frame.get("mode") in ("auto_position", "auto_heading"):
        sp = _setpoint_ned(sp)
        cs.setpoint.position = (sp[0], sp[1], 0.0)
        cs.setpoint.wxyz = quat_from_euler(0.0, 0.0, sp[2])
        cs.setpoint.visible = True
    else:
        cs.setpoint.visible = False
    cs.updates += 1
    cs.pose = tuple(float(v) for v in frame["eta"][:3])


class HullView:
    def __init__(self, engine, host: str = "127.0.0.1", port: int = 8080, hdri: str | None = None,
                 vessel: str = "cybership2"):
        import viser
        self.engine = engine
        self.updates = 0
        self._clients = 0
        self._ids: set[int] = set()
        self._scenes: dict[int, tuple[ClientScene, object]] = {}    # client id -> (its scene, its handle)
        self._geoms: dict[str, VesselGeometry] = {}                  # vessel file -> what the view draws
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.default_vessel = vessel     # shown until a scene's session is known
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port = self.server.get_port()     # viser silently moves on when the port is busy: read it back
        if self.port != port and port != 0:
            log.warning("3D view: port %d was busy, viser took %d", port, self.port)
        self._build(hdri)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self.thread = threading.Thread(target=self._run, name="dp-viewer", daemon=True)
        self.thread.start()

    # ------------------------------------------------------------------ scene
    def _build(self, hdri: str | None) -> None:
        """What every client shares: the up direction, the camera, the theme, the environment map."""
        sc = self.server.scene
        sc.set_up_direction("-z")
        cam = self.server.initial_camera      # behind, to port and above the hull, looking at it
        cam.up = (0.0, 0.0, -1.0)
        cam.position = tuple(c * 1.255 for c in CAMERA)     # Cybership II's; other vessels set their own
        cam.look_at = (0.0, 0.0, 0.0)
        sc.configure_environment_map(hdri=hdri)
        # The console embeds this view in a small panel: fold viser's control panel away so it does
        # not cover the hull, and drop the logo and the share button (the share tunnel is external).
        self.server.gui.configure_theme(control_layout="fixed", control_width="small", show_logo=False,
                                        show_share_button=False)

    def geometry(self, vessel: str) -> VesselGeometry:
        """The view of a vessel file, built once (the catalogue's validated vessel, else the file)."""
        g = self._geoms.get(vessel)
        if g is None:
            v = catalog().vessels.get(vessel) or load_vessel(vessel)
            g = self._geoms[vessel] = geometry(v)
        return g

    def vessel_of(self, session: str | None) -> str | None:
        """The vessel file a session runs (None: no such session)."""
        rec = self.engine.sessions.get(session or "")
        if rec is None:
            return None
        scen = catalog().scenarios.get(rec.scenario)
        return scen.vessel if scen is not None else None

    def _build_client(self, client, cs: ClientScene, vessel: str) -> None:
        """One client's scene for `vessel`; a scene built for another vessel is cleared first."""
        g = self.geometry(vessel)
        if cs.vessel is not None:
            client.scene.reset()
        build_scene(client.scene, g, cs)
        cs.vessel = vessel
        cs.last_frame = None
        if cs.builds > 1 or g.length != 1.255:
            # The shared start pose is Cybership II's; another vessel's client gets its own camera, at the
            # same place relative to its hull (the client reported its camera before it counts as connected).
            try:
                client.camera.position = tuple(c * g.length for c in CAMERA)
                client.camera.look_at = (0.0, 0.0, 0.0)
            except (AssertionError, AttributeError, ValueError):
                log.debug("3D view: camera of client %d not set", client.client_id)

    # ------------------------------------------------------------------ clients
    def client_count(self) -> int:
        return self._clients

    def client_sessions(self) -> dict[int, str | None]:
        """{viser client id: the session it shows} (None: it follows the session opened last)."""
        with self._lock:
            return {cid: cs.session for cid, (cs, _) in self._scenes.items()}

    def client_poses(self) -> dict[int, tuple | None]:
        """{viser client id: the pose (N, E, ψ) its scene shows now}."""
        with self._lock:
            return {cid: cs.pose for cid, (cs, _) in self._scenes.items()}

    def _session_of(self, client) -> str | None:
        """The session in the path of the client's websocket handshake (/s/<id>), if any. viser keeps the
        connection (a websockets ServerConnection, with its request) by client id."""
        try:
            conn = self.server._websock_server._live_connections.get(client.client_id)
            m = SESSION_PATH.match(conn.request.path) if conn is not None and conn.request is not None else None
        except AttributeError:      # another viser version: follow the last session, as before
            return None
        return m.group(1) if m else None

    # Our own set of client ids, not len(get_clients()): viser removes a client from get_clients()
    # before its disconnect callback runs, so counting there was one short (two viewers open, one
    # closed -> 0 -> the other froze).
    def _on_connect(self, client) -> None:
        # Never touch client.camera here: it waits for the browser's camera report and would block.
        cs = ClientScene(client.client_id, self._session_of(client))
        try:
            vessel = self.vessel_of(cs.session or self.engine.viewer_session) or self.default_vessel
            self._build_client(client, cs, vessel)
        except Exception:
            log.exception("3D view: the scene of client %d could not be built", client.client_id)
            return
        with self._lock:
            self._ids.add(client.client_id)
            self._scenes[client.client_id] = (cs, client)
            self._clients = len(self._ids)
        self._tell_engine()

    def _on_disconnect(self, client) -> None:
        with self._lock:
            self._ids.discard(client.client_id)
            self._scenes.pop(client.client_id, None)
            self._clients = len(self._ids)
        self._tell_engine()

    def watched(self) -> set[str | None]:
        with self._lock:
            return {cs.session for cs, _ in self._scenes.values()}

    def _tell_engine(self) -> None:
        try:
            self.engine.loop.call_soon_threadsafe(self.engine.set_viewer_active, self._clients > 0, self.watched())
        except RuntimeError:
            pass

    # ------------------------------------------------------------------ updates
    def _run(self) -> None:
        period = 1.0 / RATE_HZ
        nxt = time.monotonic()
        while not self._stop.is_set():
            nxt += period
            delay = nxt - time.monotonic()
            if delay < -period:
                nxt = time.monotonic()
            elif delay > 0:
                self._stop.wait(delay)
            if self._clients == 0:
                continue
            self.tick()

    def tick(self) -> None:
        """Each client's scene to its session's latest frame, rebuilt first for another vessel."""
        with self._lock:
            scenes = list(self._scenes.values())
        for cs, client in scenes:
            sid = cs.session or self.engine.viewer_session
            rec = self.engine.sessions.get(sid or "")
            text = rec.latest if rec is not None else None
            if text is None or text is cs.last_frame:
                continue
            try:
                vessel = self.vessel_of(sid)
                if vessel is not None and vessel != cs.vessel:
                    self._build_client(client, cs, vessel)
                cs.last_frame = text
                self.show(json.loads(text), cs, client)
            except (ConfigError, OSError):
                log.exception("3D view: the vessel of session %s cannot be drawn", sid)
                cs.last_frame = text
            except Exception:
                log.exception("3D view update failed")

    def show(self, frame: dict, cs: ClientScene, client) -> None:
        """Move one client's scene to one state frame."""
        with client.atomic():
            pose_scene(cs, frame)
        self.updates += 1

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(1.0)
        try:
            self.server.stop()
        except Exception:
            pass


def _setpoint_ned(sp) -> tuple[float, float, float]:
    """The DP system's setpoint as (N, E, ψ): a list [N, E, ψ] or a dict."""
    if isinstance(sp, dict):
        return (float(sp.get("north", sp.get("n", 0.0))), float(sp.get("east", sp.get("e", 0.0))),
                float(sp.get("heading", sp.get("psi", 0.0))))
    return float(sp[0]), float(sp[1]), float(sp[2])
