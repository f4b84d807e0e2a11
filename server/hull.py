"""Parametric geometry of the 3D view: a hull from a vessel file's main dimensions, its thrusters, and poses.

Body frame b as in the simulation: x forward, y starboard, z down, origin at midships on the
waterline. The view uses the NED world directly (viser's up direction set to −z).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The vessel files give L, B and T ([hull]) but no depth. The view draws one flat deck at Cybership II's
# 7 cm above its 0.11 m draft, the same fraction of T on every vessel (3.8 m on the 6 m supply vessel: between
# a supply vessel's aft working deck, ~2 m, and its forecastle deck; docs/decisions.md) [A].
FREEBOARD_PER_DRAFT = 0.07 / 0.11
CS2_LENGTH = 1.255          # the view's proportions (arrows, rudder blades, camera) were drawn at this length


@dataclass(frozen=True)
class Unit:
    """One thruster as the view draws it (body frame b: x forward, y starboard, z down)."""
    name: str
    type: str                 # tunnel, propeller, azimuth (sim/config.py)
    x: float
    y: float
    diameter: float
    capacity: float           # thrust ahead at ω_max, k_Tp ω_max² [N]: an arrow's full length
    rudder: bool = False
    direction: float = 0.0    # a tunnel's direction of positive thrust in b [rad]
    depth: float = 0.0        # its centre below the waterline [m]
    tube: float = 0.0         # a tunnel's length: the hull's local breadth at x [m]


@dataclass(frozen=True)
class VesselGeometry:
    """What the 3D view draws of one vessel file: the hull's main dimensions and its [[thrusters]]."""
    name: str
    length: float
    beam: float
    draft: float
    freeboard: float
    units: tuple[Unit, ...]

    @property
    def k(self) -> float:
        """Length ratio to Cybership II: the view's sizes that are not the vessel's own scale with it."""
        return self.length / CS2_LENGTH


def geometry(vessel) -> VesselGeometry:
    """The view of a `sim.config.Vessel`: any layout of `Vessel.thrusters`."""
    h = vessel.hull
    units = []
    for t in vessel.thrusters:
        x, y = float(t.position[0]), float(t.position[1])
        s = np.array([(x + h.length / 2) / h.length])
        local_t = float(section_draft(np.clip(s, 0, 1), h.draft)[0])
        common = dict(name=t.name, type=t.type, x=x, y=y, diameter=t.diameter, capacity=t.k_tp * t.omega_max ** 2)
        if t.type == "tunnel":
            depth = 0.6 * h.draft
            units.append(Unit(**common, direction=math.radians(t.direction_deg), depth=depth,
                              tube=2.0 * breadth_at(float(np.clip(s, 0, 1)[0]), depth, h.beam, h.draft)))
        elif t.type == "propeller":
            units.append(Unit(**common, rudder=t.rudder is not None, depth=0.7 * h.draft))
        else:      # an azimuth: its pod hangs below the keel
            units.append(Unit(**common, depth=local_t))
    return VesselGeometry(vessel.name, h.length, h.beam, h.draft, FREEBOARD_PER_DRAFT * h.draft, tuple(units))


def half_breadth(s: np.ndarray, beam: float) -> np.ndarray:
    """Half-breadth at s = (x + L/2)/L ∈ [0, 1] (stern → bow): a slightly narrowed transom, a parallel
    midbody and an elliptic bow that closes at the stem."""
    b = np.full_like(s, beam / 2.0)
    stern = s < 0.12
    b[stern] *= 0.82 + 0.18 * s[stern] / 0.12
    bow = s > 0.55
    b[bow] *= np.sqrt(np.clip(1.0 - ((s[bow] - 0.55) / 0.45) ** 2, 0.0, 1.0))
    return np.maximum(b, 0.002 * beam)


def section_draft(s: np.ndarray, draft: float) -> np.ndarray:
    """Keel depth along the hull: a run rising toward the transom and a raked forefoot."""
    t = np.full_like(s, draft)
    t *= np.clip(0.55 + 0.45 * s / 0.2, 0.55, 1.0)
    t *= np.clip(1.0 - 0.6 * (s - 0.85) / 0.15, 0.4, 1.0)
    return t


def breadth_at(s: float, depth: float, beam: float, draft: float) -> float:
    """Half-breadth of hull_mesh's section at s, `depth` below the waterline: the point of its superellipse
    bilge |y| = b |sin θ|^k, z = t |cos θ|^k at that z (0 below the keel). A tunnel's tube ends there."""
    b = float(half_breadth(np.array([s]), beam)[0])
    t = float(section_draft(np.array([s]), draft)[0])
    if depth <= 0.0:
        return b
    if depth >= t:
        return 0.0
    k = 2.0 / 2.6
    c = (depth / t) ** (1.0 / k)
    return b * math.sqrt(1.0 - c * c) ** k


def hull_mesh(length: float = 1.255, beam: float = 0.29, draft: float = 0.11, freeboard: float = 0.07,
              n_x: int = 41, n_bottom: int = 13) -> tuple[np.ndarray, np.ndarray]:
    """Closed triangle mesh (vertices (V, 3) float32, faces (F, 3) uint32) of the hull in b.

    Each station is a U-shaped section: vertical topsides from the deck (z = −freeboard) to the
    waterline, then a superellipse bilge down to the keel at the local draft."""
    s = np.linspace(0.0, 1.0, n_x)
    x = (s - 0.5) * length
    b = half_breadth(s, beam)
    t = section_draft(s, draft)
    th = np.linspace(-math.pi / 2, math.pi / 2, n_bottom)      # port waterline → keel → starboard
    k = 2.0 / 2.6                                               # superellipse exponent 2/n, n = 2.6
    ring_y = np.concatenate(([-1.0], np.sign(np.sin(th)) * np.abs(np.sin(th)) ** k, [1.0]))
    ring_z = np.concatenate(([-1.0], np.abs(np.cos(th)) ** k, [-1.0]))
    m = ring_y.size                                             # deck, bottom curve, deck
    verts = np.empty((n_x, m, 3))
    verts[:, :, 0] = x[:, None]
    verts[:, :, 1] = b[:, None] * ring_y[None, :]
    z = t[:, None] * ring_z[None, :]
    z[:, 0] = z[:, -1] = -freeboard
    verts[:, :, 2] = z
    verts = verts.reshape(-1, 3)
    faces = []
    for i in range(n_x - 1):
        for j in range(m - 1):
            a, c = i * m + j, (i + 1) * m + j
            faces += [(a, c, a + 1), (a + 1, c, c + 1)]
        # deck strip between the port and starboard deck edges
        faces += [(i * m, i * m + m - 1, (i + 1) * m), ((i + 1) * m, i * m + m - 1, (i + 1) * m + m - 1)]
    # transom and stem: fans around the centre of the end sections
    centres = []
    for _ in (0, n_x - 1):
        centres.append(len(verts) + len(centres))
    ends = np.array([[x[0], 0.0, verts[:m, 2].mean()], [x[-1], 0.0, verts[-m:, 2].mean()]])
    for ci, i in zip(centres, (0, n_x - 1)):
        for j in range(m):
            faces.append((ci, i * m + j, i * m + (j + 1) % m))
    verts = np.vstack([verts, ends])
    return verts.astype(np.float32), np.asarray(faces, dtype=np.uint32)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of R = Rz(ψ) Ry(θ) Rx(φ), the zyx convention of Fossen (2.15)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def rotate(q: tuple[float, float, float, float], v) -> np.ndarray:
    """Rotate vector v by the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r @ np.asarray(v, dtype=float)


def vessel_pose(frame: dict) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """World position (N, E, heave; z down) and orientation of the hull from a state frame."""
    eta, att = frame["eta"], frame["attitude"]
    return (eta[0], eta[1], att["heave"]), quat_from_euler(att["roll"], att["pitch"], eta[2])
