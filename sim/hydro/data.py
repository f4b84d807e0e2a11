"""Typed hydrodynamic data of one vessel, read from the MSS `vessel` .mat structure or a project .npz.

Conventions (established in docs/unified-model.md §2, checked in tests/test_unified_waves.py):
- Body axes x forward, y starboard, z down; origin O midships (L_pp/2), on the waterline, centreline.
  MRB, A, B, C are about O (the MSS reader moved them there).
- The force, motion and drift RAOs of the .mat file are about the ShipX origin P = (x_CG, 0, 0)
  (the heave and pitch equations close there to 1e-5, not at O). `read_mat` moves them to O:
  τ_O = Hᵀ(r_P) τ_P, ν_O = H(r_P)⁻¹ ν_P (Fossen (2005) eq. (49)), and re-references their phases to
  the wave elevation at O (factor e^{−jk x_P cos β}, deep water k = ω²/g).
- Heading β = direction the waves propagate to, relative to the bow: 0 following, 90° waves from port
  (pushing to starboard), 180° head seas.
- Phase: a unit wave ζ = cos(ωt) at O gives τ_i = |F_i| cos(ωt + ∠F_i), i.e. F = τ/ζ with e^{+jωt}.
- Drift coefficients [N/m², N m/m²]: mean force of a regular wave of amplitude a is a²·drift; the MSS
  cells 1, 2, 3 are surge, sway and yaw (stored here as DOF rows 0, 1, 5).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np


@dataclass
class HydroData:
    name: str
    rho: float
    g: float
    lpp: float
    beam: float
    draft: float
    mass: float
    nabla: float
    gm_t: float
    gm_l: float
    cg: np.ndarray            # (3,) CG relative to O [m], z down
    freqs: np.ndarray         # (nf,) rad/s
    velocities: np.ndarray    # (nv,) m/s
    headings: np.ndarray      # (nh,) rad, β as above
    MRB: np.ndarray           # (6, 6) about O
    A: np.ndarray             # (nv, nf, 6, 6) potential added mass
    B: np.ndarray             # (nv, nf, 6, 6) potential damping
    C: np.ndarray             # (6, 6) hydrostatic restoring about O
    Bv: np.ndarray            # (nf, 6, 6) viscous damping (MSS: β e^{−ω} in 1, 2, 6; constant roll)
    force_rao: np.ndarray     # (nv, 6, nf, nh) complex, per unit amplitude, about O
    motion_rao: np.ndarray    # (6, nf, nh) complex, zero speed, about O (translations m/m, angles rad/m)
    drift: np.ndarray         # (nv, 6, nf, nh) mean drift coefficients, about O
    extra: dict = field(default_factory=dict)   # identification results and reference figures

    def speed_index(self, U: float) -> int:
        """The data speed equal to U (to 1 cm/s); the plant does not interpolate between speeds."""
        i = int(np.argmin(np.abs(self.velocities - U)))
        if abs(self.velocities[i] - U) > 0.01:
            raise ValueError(f"U: {U} m/s has no data (allowed: {np.round(self.velocities, 3).tolist()} m/s)")
        return i

    # The wave tables dominate the file; single precision (7 digits) keeps it small and loses nothing
    # of data printed by ShipX to 5-6 digits. Everything else is stored in double.
    SINGLE = ("force_rao", "motion_rao", "drift")

    def save(self, path: str | Path) -> None:
        arrays = {}
        for f in fields(self):
            if f.name == "extra":
                continue
            a = np.asarray(getattr(self, f.name))
            if f.name in self.SINGLE:
                a = a.astype(np.complex64 if np.iscomplexobj(a) else np.float32)
            arrays[f.name] = a
        for k, v in self.extra.items():
            arrays["x_" + k] = np.asarray(v)
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> HydroData:
        with np.load(path, allow_pickle=False) as z:
            kw = {}
            for f in fields(cls):
                if f.name == "extra":
                    continue
                v = z[f.name]
                if f.name in cls.SINGLE:
                    v = v.astype(np.complex128 if np.iscomplexobj(v) else np.float64)
                kw[f.name] = str(v) if f.name == "name" else (float(v) if v.ndim == 0 else v)
            kw["extra"] = {k[2:]: z[k] for k in z.files if k.startswith("x_")}
        return cls(**kw)


def skew(a) -> np.ndarray:
    """S(a), a × b = S(a) b (Fossen (2005) eq. (16))."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def h_matrix(r) -> np.ndarray:
    """H(r) = [[I, Sᵀ(r)], [0, I]] (Fossen (2005) eq. (49)): ν_P = H(r_P) ν_O."""
    h = np.eye(6)
    h[:3, 3:] = skew(r).T
    return h


def _cells(cell, nv: int) -> np.ndarray:
    """MSS 6-element cell of (nf, nh, 10) arrays -> (nv, 6, nf, nh); the last axis is the speed index."""
    out = np.stack([np.asarray(c, dtype=float) for c in cell])      # (6, nf, nh, 10)
    return np.moveaxis(out, 3, 0)[:nv]


def read_mat(path: str | Path) -> HydroData:
    """Read an MSS `vessel` structure (scipy.io.loadmat) and move every quantity to the conventions above."""
    from scipy.io import loadmat
    v = loadmat(str(path), squeeze_me=True, struct_as_record=False)["vessel"]
    m = v.main
    vel = np.atleast_1d(np.asarray(v.velocities, dtype=float))
    nv = len(vel)
    A, B, C = (np.asarray(x, dtype=float) for x in (v.A, v.B, v.C))
    if A.ndim == 3:
        A, B, C = A[..., None], B[..., None], C[..., None]
    A = np.transpose(A, (3, 2, 0, 1))
    B = np.transpose(B, (3, 2, 0, 1))
    # At U = 0, A and B are symmetric to 1e-18; symmetrise so the fits of (i, j) and (j, i) agree.
    # At U > 0 they are not (the strip-theory speed terms, e.g. A35 = A35⁰ − (U/ω²) B33⁰): kept as given.
    i0 = int(np.argmin(np.abs(vel)))
    if vel[i0] == 0.0:
        A[i0] = 0.5 * (A[i0] + A[i0].swapaxes(-1, -2))
        B[i0] = 0.5 * (B[i0] + B[i0].swapaxes(-1, -2))
    Cs = np.asarray(C[:, :, -1, 0])                       # hydrostatics: the same at every frequency
    Bv = np.asarray(v.Bv, dtype=float)
    Bv = np.transpose(Bv[..., 0] if Bv.ndim == 4 else Bv, (2, 0, 1))    # zero-speed viscous damping
    freqs = np.asarray(v.freqs, dtype=float)
    heads = np.asarray(v.headings, dtype=float)
    cg = np.array([float(m.CG[0]), 0.0, float(m.T) - float(m.CG[2])])   # CG given from L_pp/2 and the keel
    rP = np.array([cg[0], 0.0, 0.0])
    H = h_matrix(rP)
    HT, Hinv = H.T, np.linalg.inv(H)
    k = freqs ** 2 / float(m.g)
    shift = np.exp(-1j * np.outer(k, rP[0] * np.cos(heads)))          # (nf, nh) phase reference P -> O

    def rao(obj) -> np.ndarray:
        amp, ph = _cells(obj.amp, nv), _cells(obj.phase, nv)
        return amp * np.exp(1j * ph)

    F = np.einsum("ij,vjfh->vifh", HT, rao(v.forceRAO)) * shift
    X = np.einsum("ij,jfh->ifh", Hinv, rao(v.motionRAO)[0]) * shift
    dr3 = _cells(v.driftfrc.amp, nv)[:, :3]
    drift = np.zeros((nv, 6) + dr3.shape[2:])
    drift[:, 0], drift[:, 1], drift[:, 5] = dr3[:, 0], dr3[:, 1], dr3[:, 2]
    drift = np.einsum("ij,vjfh->vifh", HT, drift)
    return HydroData(
        name=Path(path).stem, rho=float(m.rho), g=float(m.g), lpp=float(m.Lpp), beam=float(m.B),
        draft=float(m.T), mass=float(m.m), nabla=float(m.nabla), gm_t=float(m.GM_T), gm_l=float(m.GM_L),
        cg=cg, freqs=freqs, velocities=vel, headings=heads, MRB=np.asarray(v.MRB, dtype=float),
        A=A, B=B, C=Cs, Bv=Bv, force_rao=F, motion_rao=X, drift=drift)
