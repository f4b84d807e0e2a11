"""Parametric geometry of the 3D view: the Cybership II hull from its main dimensions, and poses.

Body frame b as in the simulation: x forward, y starboard, z down, origin at midships on the
waterline. The view uses the NED world directly (viser's up direction set to −z).
"""
from __future__ import annotations

import math

import numpy as np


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
