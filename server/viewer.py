"""The 3D hull view: a viser server in this process, on its own port; each browser sees its own session.

Every viser client gets its own scene (viser's client-scoped handles, `client.scene`), showing the session
its console named: the console loads the view with `?websocket=ws://HOST:PORT/s/<session>`, viser's client
opens its websocket on that path, and the path of the connection's handshake request says the session (a
client on any other path follows the session a console opened last, as before). So two trainees on two
sessions each see their own vessel.

The scene is in NED (viser's up direction is −z): the hull (server/hull.py, Cybership II's main
dimensions), rudders turning with δ, propellers and the bow tunnel, an arrow per actuator for its
force, the setpoint and the sea surface. The view is vessel-centred: the hull stays above the origin and
the world (grid, setpoint) moves by −(N, E) under it. A thread updates the poses at up to 50 Hz from the latest
state frame of each client's session, and only while a viser client is connected.
The environment map is off by default: it stalls software WebGL for seconds.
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

from server.hull import hull_mesh, quat_from_euler, vessel_pose
from sim.config import load_vessel

log = logging.getLogger("server.viewer")
RATE_HZ = 50.0
ARROW_M_PER_CAPACITY = 0.35   # arrow length at full thrust [m]
SESSION_PATH = re.compile(r"^/s/([0-9a-f]{1,32})/?(?:\?.*)?$")


@dataclass
class ClientScene:
    """One viser client's own scene and the session it shows (None: the session a console opened last)."""
    client_id: int
    session: str | None
    world: object = None
    vessel_frame: object = None
    sea: object = None
    rudders: list = field(default_factory=list)
    arrows: object = None
    setpoint: object = None
    last_frame: str | None = None
    updates: int = 0
    pose: tuple | None = None        # (N, E, ψ) of the frame shown last


class HullView:
    def __init__(self, engine, host: str = "127.0.0.1", port: int = 8080, hdri: str | None = None,
                 vessel: str = "cybership2"):
        import viser
        self.engine = engine
        self.updates = 0
        self._clients = 0
        self._ids: set[int] = set()
        self._scenes: dict[int, tuple[ClientScene, object]] = {}    # client id -> (its scene, its handle)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port = self.server.get_port()     # viser silently moves on when the port is busy: read it back
        if self.port != port and port != 0:
            log.warning("3D view: port %d was busy, viser took %d", port, self.port)
        self.vessel = load_vessel(vessel)
        a = self.vessel.actuators
        zf = -0.09    # force arrows just above the deck (z = −freeboard), from above each actuator
        self.origins = np.array([[a.port_xy[0], a.port_xy[1], zf], [a.starboard_xy[0], a.starboard_xy[1], zf],
                                 [a.bow_x, 0.0, zf]], dtype=np.float32)
        m, b = a.main, a.bow
        self.capacity = np.array([m.k_tp * m.omega_max ** 2] * 2 + [b.k_tp * b.omega_max ** 2])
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
        cam.position = (-1.3, -1.0, -0.75)
        cam.look_at = (0.0, 0.0, 0.0)
        sc.configure_environment_map(hdri=hdri)
        # The console embeds this view in a small panel: fold viser's control panel away so it does
        # not cover the hull, and drop the logo and the share button (the share tunnel is external).
        self.server.gui.configure_theme(control_layout="fixed", control_width="small", show_logo=False,
                                        show_share_button=False)

    def _build_client(self, client, cs: ClientScene) -> None:
        """One client's hull, world and arrows, on its own scene handle."""
        v = self.vessel
        h, a = v.hull, v.actuators
        sc = client.scene
        # Vessel-centred: the hull stays above the origin (camera controls keep working) and the world
        # (grid, setpoint) is shifted by −(N, E), so the grid lines show the motion.
        cs.world = sc.add_frame("/world", show_axes=False)
        sc.add_grid("/world/grid", width=40.0, height=40.0, plane="xy", cell_size=0.25, section_size=1.0,
                    infinite_grid=True, cell_color=(170, 190, 210), section_color=(110, 140, 170),
                    position=(0.0, 0.0, -0.002))   # just above the water (z down)
        sea_v = np.array([[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], dtype=np.float32)
        cs.sea = sc.add_mesh_simple("/sea", sea_v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32),
                                    color=(40, 110, 170), opacity=0.45, side="double", cast_shadow=False)
        cs.vessel_frame = sc.add_frame("/vessel", show_axes=False)
        verts, faces = hull_mesh(h.length, h.beam, h.draft)
        sc.add_mesh_simple("/vessel/hull", verts, faces, color=(225, 120, 40), side="double")
        # Propellers (discs along x) and rudders (plates behind them, turning with δ about the stock).
        for name, (x, y) in (("port", a.port_xy), ("starboard", a.starboard_xy)):
            zc = 0.7 * h.draft
            sc.add_cylinder(f"/vessel/prop_{name}", radius=a.main.diameter / 2, height=0.008, color=(200, 190, 60),
                            wxyz=quat_from_euler(0.0, math.pi / 2, 0.0), position=(x, y, zc))
            stock = sc.add_frame(f"/vessel/rudder_{name}", show_axes=False, position=(x - 0.035, y, zc))
            sc.add_box(f"/vessel/rudder_{name}/blade", color=(60, 60, 70), dimensions=(0.045, 0.004, 0.07),
                       position=(-0.0225, 0.0, 0.0))
            cs.rudders.append(stock)
        sc.add_cylinder("/vessel/bow_tunnel", radius=a.bow.diameter / 2, height=h.beam * 0.8, color=(90, 90, 100),
                        wxyz=quat_from_euler(math.pi / 2, 0.0, 0.0), position=(a.bow_x, 0.0, 0.6 * h.draft))
        cs.arrows = sc.add_arrows("/vessel/forces", self._arrow_points(np.zeros((3, 2))),
                                  colors=np.array([[220, 40, 40], [40, 170, 60], [240, 200, 30]], dtype=np.uint8),
                                  shaft_radius=0.006, head_radius=0.015, head_length=0.04)
        cs.setpoint = sc.add_frame("/world/setpoint", axes_length=0.25, axes_radius=0.006, visible=False)
        sc.add_label("/vessel/label", v.name, position=(0.0, 0.0, -0.25))

    def _arrow_points(self, forces: np.ndarray) -> np.ndarray:
        """Arrows from each actuator along its body force (Fx, Fy), length ∝ force / capacity."""
        f = np.asarray(forces, dtype=float)
        d = np.zeros((3, 3))
        d[:, :2] = f / self.capacity[:, None] * ARROW_M_PER_CAPACITY
        # A zero-length arrow renders as a point artefact: keep a tiny stub.
        d[np.linalg.norm(d, axis=1) < 1e-4, 0] = 1e-4
        pts = np.stack([self.origins, self.origins + d], axis=1)
        return pts.astype(np.float32)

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
            self._build_client(client, cs)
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
            with self._lock:
                scenes = list(self._scenes.values())
            for cs, client in scenes:
                rec = self.engine.sessions.get(cs.session or self.engine.viewer_session or "")
                text = rec.latest if rec is not None else None
                if text is None or text is cs.last_frame:
                    continue
                cs.last_frame = text
                try:
                    self.show(json.loads(text), cs, client)
                except Exception:
                    log.exception("3D view update failed")

    def show(self, frame: dict, cs: ClientScene, client) -> None:
        """Move one client's scene to one state frame."""
        pos, q = vessel_pose(frame)
        acts = frame["actuators"]
        # the arrows and rudders of the viewer's vessel; a session of another layout moves the hull only
        drawn = all(n in acts for n in ("port", "starboard", "bow"))
        forces = np.array([acts[n]["force"] for n in ("port", "starboard", "bow")]) if drawn else np.zeros((3, 2))
        waves = frame.get("environment", {}).get("waves", {})
        gnc = frame.get("gnc") or {}
        sp = gnc.get("setpoint")
        with client.atomic():
            cs.world.position = (-pos[0], -pos[1], 0.0)
            cs.vessel_frame.position = (0.0, 0.0, pos[2])
            cs.vessel_frame.wxyz = q
            for stock, name in zip(cs.rudders, ("port", "starboard")):
                stock.wxyz = quat_from_euler(0.0, 0.0, acts.get(name, {}).get("delta", 0.0))
            cs.arrows.points = self._arrow_points(forces)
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
