"""The third-order reference model's step (sim/dp/reference.py; Fossen 2005 / Lindegaard 2003 Sec. 5.2):

    ⃛η_d = ω³ (η_r − η_d) − (2ζ + 1) ω² η̇_d − (2ζ + 1) ω η̈_d,

per DOF, semi-implicit Euler (a, then v, then η), with |a| ≤ a_max and |v| ≤ v_max. Beyond the
speed limit (entered at speed) it brakes down to it at `brake`, the deceleration ramped in over
`ramp_time` so the feed-forward M ν̇_d does not step.
"""
from __future__ import annotations

import math

from sim.kernels import njit
from sim.kernels.control import wrap


@njit
def sign(x):
    return (x > 0) - (x < 0)


@njit
def step(pos, vel, acc, setpoint, omega, zeta, v_max, a_max, brake, ramp_time, h):
    """One control period. Returns (η_d⁺, v⁺, a⁺)."""
    pos, vel, acc = pos.copy(), vel.copy(), acc.copy()
    e = setpoint - pos
    e[2] = wrap(e[2])                                   # the short way round
    for i in range(3):
        w, vmax, amax = omega[i], v_max[i], a_max[i]
        if abs(vel[i]) > vmax + 1e-12:
            target = -math.copysign(brake[i], vel[i])
            ramp = brake[i] * h / ramp_time[i]
            a = min(max(target, acc[i] - ramp), acc[i] + ramp)
            v = vel[i] + h * a
            v = math.copysign(max(abs(v), vmax), vel[i]) if v * vel[i] > 0 else math.copysign(vmax, vel[i])
            pos[i] += h * v
            vel[i], acc[i] = v, a
            continue
        jerk = w ** 3 * e[i] - (2 * zeta + 1) * w ** 2 * vel[i] - (2 * zeta + 1) * w * acc[i]
        a = min(max(acc[i] + h * jerk, -amax), amax)
        if abs(vel[i]) >= vmax - 1e-12 and sign(a) == sign(vel[i]):
            a = 0.0                                     # at the speed limit: no wind-up of a
        v = min(max(vel[i] + h * a, -vmax), vmax)
        pos[i] += h * v
        vel[i], acc[i] = v, a
    return pos, vel, acc

