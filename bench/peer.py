"""Load the peer simulator (PythonVehicleSimulator, MIT) for benchmarking only.

The peer is not part of this repository: set PEER_SIM_SRC to the `src` folder of a checkout of
https://github.com/cybergalactic/PythonVehicleSimulator. A copy may lack its `lib/` package (its
.gitignore drops `lib/`). When the real package is not importable, this module registers
stand-ins for the few textbook helpers its `supply` vessel uses (sat, ssa, Rzyx, Tzyx,
attitudeEuler and the pole-placement DP PID of Fossen 2021, Alg. 12.x), written here from the
equations, so that one step of the peer's DP loop does the same arithmetic as upstream: DP PID +
pseudo-inverse allocation + Euler dynamics + 6-DOF Euler-angle kinematics. No peer code is copied
into this project.
"""
from __future__ import annotations

import importlib.util
import math
import os
import sys
import types
from pathlib import Path

import numpy as np

ENV = "PEER_SIM_SRC"


class PeerMissing(RuntimeError):
    """PEER_SIM_SRC is unset or does not hold the peer's supply vessel."""


def _sat(x, lo, hi):
    return min(max(x, lo), hi)


def _ssa(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _rzyx(phi, theta, psi):
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                     [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                     [-st, ct * sf, cf * ct]])


def _tzyx(phi, theta):
    cf, sf, ct, tt = math.cos(phi), math.sin(phi), math.cos(theta), math.tan(theta)
    return np.array([[1, sf * tt, cf * tt], [0, cf, -sf], [0, sf / ct, cf / ct]])


def _attitude_euler(eta, nu, h):
    p_dot = _rzyx(eta[3], eta[4], eta[5]) @ nu[0:3]
    v_dot = _tzyx(eta[3], eta[4]) @ nu[3:6]
    eta = eta.copy()
    eta[0:3] = eta[0:3] + h * p_dot
    eta[3:6] = eta[3:6] + h * v_dot
    return eta


def _dp_pole_placement(e_int, M3, D3, eta3, nu3, x_d, y_d, psi_d, wn, zeta, eta_ref, h):
    # Kp = ωn² M, Kd = 2ζωn M − D, Ki = ωn/10 Kp; τ = −Rᵀ Kp e − Rᵀ Kd R ν − Rᵀ Ki ∫e.
    kp = wn @ wn @ M3
    kd = 2.0 * zeta @ wn @ M3 - D3
    ki = 0.1 * wn @ kp
    e = eta3 - eta_ref
    e[2] = _ssa(e[2])
    r = _rzyx(0.0, 0.0, eta3[2])
    tau = -(r.T @ kp) @ e - (r.T @ kd @ r) @ nu3 - (r.T @ ki) @ e_int
    t = 5.0 * np.array([1 / wn[0][0], 1 / wn[1][1], 1 / wn[2][2]])
    x_d += h * (eta_ref[0] - x_d) / t[0]
    y_d += h * (eta_ref[1] - y_d) / t[1]
    psi_d += h * (eta_ref[2] - psi_d) / t[2]
    e_int += h * e
    return tau, e_int, x_d, y_d, psi_d


def load():
    """Return (supply class, attitudeEuler, 'upstream' | 'stand-in lib'); PeerMissing without the peer."""
    baseline = Path(os.environ.get(ENV, ""))
    path = baseline / "python_vehicle_simulator" / "vehicles" / "supply.py"
    if not os.environ.get(ENV) or not path.is_file():
        raise PeerMissing(f"set {ENV} to the src/ folder of a PythonVehicleSimulator checkout "
                          f"(no {path} found)")
    if str(baseline) not in sys.path:
        sys.path.insert(0, str(baseline))
    try:
        from python_vehicle_simulator.lib.gnc import attitudeEuler  # noqa: F401
        origin = "upstream"
    except ImportError:
        lib = types.ModuleType("python_vehicle_simulator.lib")
        lib.__path__ = []
        gnc = types.ModuleType("python_vehicle_simulator.lib.gnc")
        gnc.sat, gnc.ssa, gnc.Rzyx, gnc.Tzyx, gnc.attitudeEuler = _sat, _ssa, _rzyx, _tzyx, _attitude_euler
        control = types.ModuleType("python_vehicle_simulator.lib.control")
        control.DPpolePlacement = _dp_pole_placement
        sys.modules.update({"python_vehicle_simulator.lib": lib, "python_vehicle_simulator.lib.gnc": gnc,
                            "python_vehicle_simulator.lib.control": control})
        origin = "stand-in lib"
    # Load supply.py on its own: the package __init__ imports every vehicle and their helpers.
    spec = importlib.util.spec_from_file_location("pvs_supply", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from python_vehicle_simulator.lib.gnc import attitudeEuler
    return mod.supply, attitudeEuler, origin
