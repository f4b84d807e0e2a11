"""Thrust allocation kernels: the inverse actuator map (App. D.4, docs/theory/allocation.md §4) and
the rudder allocation's 2-D geometry (Sec. 7.3, docs/theory/allocation.md §3).

Actuator constants `mp` = [k_Tp, k_Tn, k_Lω, C_L1, C_L2, k_Dω, C_D1, C_D2, bow k_Tp, bow k_Tn,
ω_max main, ω_max bow, δ_max] (sim/dp/allocation/inverse.py, ActuatorModel.params()); positions
`xy` (3, 2). Inverse methods: 0 = exact (Newton on (E.6)-(E.8) seeded by variant c), 1/2/3 = the
closed forms a/b/c (Tables D.4/D.5).
"""
from __future__ import annotations

import math

import numpy as np

from sim.kernels import njit

LATERAL_EPS = 1e-12     # lateral forces at or below this are exactly zero (δ = 0)
OMEGA_SLACK = 1e-9      # ω within this relative margin of ω_max is clipped without the flag
# (cL1, cL2, cD1, cD2) of variants a, b, c (D.71)-(D.75); variant c divides |Fy| by (1 + k Fx)
VARIANTS = np.array([[0.3396, 0.0883, 0.1559, 0.0405],
                     [0.3189, 0.0871, 0.1464, 0.0400],
                     [0.3341, 0.4168, 0.1529, 0.1923]])
C_DEN = np.array([3.512, 3.366])


# ----------------------------------------------------------------------------- forward
@njit
def main_forces(mp, w, d):
    """(F_x, F_y) of one propeller-rudder unit (E.5)-(E.8); no rudder force astern."""
    if w < 0.0:
        return -mp[1] * w * w, 0.0
    t = mp[0] * w * w
    ad = abs(d)
    drag = t * (1.0 + mp[5] * w) * (mp[6] * ad + mp[7] * d * d)
    lift = t * (1.0 + mp[2] * w) * (mp[3] + mp[4] * ad) * d
    return t - drag, lift


@njit
def bow_force(mp, w):
    """(E.5), (D.52)."""
    return (mp[8] if w >= 0.0 else mp[9]) * abs(w) * w


@njit
def tau_of(mp, xy, omega, delta):
    """τ = Σ [F_x, F_y, l_x F_y − l_y F_x] (7.5) of a command (ω, δ)."""
    f1x, f1y = main_forces(mp, omega[0], delta[0])
    f2x, f2y = main_forces(mp, omega[1], delta[1])
    f3 = bow_force(mp, omega[2])
    tau = np.empty(3)
    tau[0] = f1x + f2x
    tau[1] = f1y + f2y + f3
    tau[2] = xy[0, 0] * f1y - xy[0, 1] * f1x + xy[1, 0] * f2y - xy[1, 1] * f2x + xy[2, 0] * f3
    return tau


# ----------------------------------------------------------------------------- inverse
@njit
def astern_or_plain(k_tp, k_tn, f):
    """Shaft speed for a pure thrust f (δ = 0), inverting (E.5)."""
    return math.sqrt(f / k_tp) if f >= 0.0 else -math.sqrt(-f / k_tn)


@njit
def thrust_at(mp, fx, x, dd):
    """ω from T = F_x / (1 − C_D(x) ΔD̂) (D.49); NaN when 1 − C_D ΔD̂ ≤ 0."""
    den = 1.0 - (mp[6] * x + mp[7] * x * x) * dd
    if den <= 0.0:
        return np.nan
    return math.sqrt(fx / den / mp[0])


@njit
def closed_form(mp, fx, fy_abs, variant):
    """Steps 2-3 of docs/theory/allocation.md §4 (variant 1/2/3 = a/b/c): x = |δ| from the quadratic
    a x² + b x − tan β = 0 (D.48), then ω (D.49). Returns (attainable, ω or NaN, x)."""
    cl1, cl2, cd1, cd2 = VARIANTS[variant - 1, 0], VARIANTS[variant - 1, 1], VARIANTS[variant - 1, 2], \
        VARIANTS[variant - 1, 3]
    sx = math.sqrt(fx)
    if variant == 1:
        dl, dd = 1.0 + cl1 * sx + cl2 * fy_abs, 1.0 + cd1 * sx + cd2 * fy_abs
    elif variant == 2:
        sy = math.sqrt(fy_abs)
        dl, dd = 1.0 + cl1 * sx + cl2 * sy, 1.0 + cd1 * sx + cd2 * sy
    else:
        dl = 1.0 + cl1 * sx + cl2 * fy_abs / (1.0 + C_DEN[0] * fx)
        dd = 1.0 + cd1 * sx + cd2 * fy_abs / (1.0 + C_DEN[1] * fx)
    t = fy_abs / fx                                              # tan β (D.48)
    a = dl * mp[4] + t * dd * mp[7]
    b = dl * mp[3] + t * dd * mp[6]
    disc = b * b + 4.0 * a * t
    if disc < 0.0 or b + math.sqrt(disc) <= 0.0:
        return False, np.nan, np.nan
    x = 2.0 * t / (b + math.sqrt(disc))     # smallest positive root, stable form
    return True, thrust_at(mp, fx, x, dd), x


@njit
def newton(mp, fx, fy, w, x, tol, iters):
    """Solve (E.6)-(E.8) for (ω, x = |δ|) given F_x > 0 and F_y = fy > 0. Returns (ω, x, converged)."""
    k, kdw, klw, d1, d2, l1, l2 = mp[0], mp[5], mp[2], mp[6], mp[7], mp[3], mp[4]
    eps = tol * math.hypot(fx, fy)
    for _ in range(iters + 1):
        t = k * w * w
        cd = d1 * x + d2 * x * x
        cl = l1 * x + l2 * x * x
        gd = 1.0 + kdw * w
        gl = 1.0 + klw * w
        r1 = t * (1.0 - gd * cd) - fx
        r2 = t * gl * cl - fy
        if abs(r1) <= eps and abs(r2) <= eps:
            return w, x, True
        j11 = k * (2.0 * w * (1.0 - gd * cd) - w * w * kdw * cd)
        j12 = -t * gd * (d1 + 2.0 * d2 * x)
        j21 = k * (2.0 * w * gl + w * w * klw) * cl
        j22 = t * gl * (l1 + 2.0 * l2 * x)
        det = j11 * j22 - j12 * j21
        if det == 0.0 or not math.isfinite(det):
            break
        w -= (r1 * j22 - r2 * j12) / det
        x -= (j11 * r2 - j21 * r1) / det
        if not (w > 0.0 and math.isfinite(x)):
            break
    return w, x, False


@njit
def surge_at_max_rudder(mp, fx, x, tol, iters):
    """Step 4 with the exact model: keep F_x at |δ| = x, solve k ω²(1 − (1 + k_Dω ω) C_D) = F_x."""
    cd = mp[6] * x + mp[7] * x * x
    w = math.sqrt(fx / (mp[0] * max(1.0 - cd, 1e-6)))
    for _ in range(iters + 2):
        g = 1.0 - (1.0 + mp[5] * w) * cd
        r = mp[0] * w * w * g - fx
        if abs(r) <= tol * fx:
            break
        dr = mp[0] * (2.0 * w * g - w * w * mp[5] * cd)
        if dr <= 0.0:
            break
        w -= r / dr
    return w


@njit
def inverse_main(mp, fx, fy, method, tol, iters):
    """(F_x, F_y) of a propeller-rudder unit -> (ω, δ, saturated) (D.48)-(D.49), steps 1-4 of §4."""
    w_max = mp[10]
    fy_abs = abs(fy)
    sat = False
    w = 0.0
    if fy_abs <= LATERAL_EPS or fx <= 0.0:                     # step 1: δ = 0
        sat = fy_abs > LATERAL_EPS
        w, d = astern_or_plain(mp[0], mp[1], fx), 0.0
    else:
        ok, w_seed, x_seed = closed_form(mp, fx, fy_abs, 3 if method == 0 else method)
        seeded = ok and not math.isnan(w_seed)
        have_x = False
        x = 0.0
        if method == 0:
            w0, x0 = (w_seed, x_seed) if seeded else (math.sqrt(fx / mp[0]), mp[12])
            w, x, have_x = newton(mp, fx, fy_abs, w0, x0, tol, iters)
        elif seeded:
            w, x, have_x = w_seed, x_seed, True
        if not have_x or x > mp[12]:                            # step 4: clamp the rudder
            sat = True
            x = mp[12]
            if method == 0:
                w = surge_at_max_rudder(mp, fx, x, tol, iters)
            else:
                w = thrust_at(mp, fx, x, 1.0 + VARIANTS[method - 1, 2] * math.sqrt(fx))   # ΔD̂ at F_x
                w = w if not math.isnan(w) else w_max
        d = math.copysign(x, fy)
    if abs(w) > w_max:
        sat = sat or abs(w) > w_max * (1.0 + OMEGA_SLACK)
        w = math.copysign(w_max, w)
    return w, d, sat


@njit
def inverse_bow(mp, f):
    """Bow sway force -> (ω₃, saturated); ω₃ > 0 pushes to starboard."""
    w = astern_or_plain(mp[8], mp[9], f)
    w_max = mp[11]
    if abs(w) > w_max:
        return math.copysign(w_max, w), abs(w) > w_max * (1.0 + OMEGA_SLACK)
    return w, False


@njit
def command(u, mp, xy, method, tol, iters):
    """u = [u1x, u1y, u2x, u2y, u3] -> (ω (3), δ (2), saturated (3), the τ of that command)."""
    omega, delta, sat = np.empty(3), np.empty(2), np.empty(3, dtype=np.bool_)
    omega[0], delta[0], sat[0] = inverse_main(mp, u[0], u[1], method, tol, iters)
    omega[1], delta[1], sat[1] = inverse_main(mp, u[2], u[3], method, tol, iters)
    omega[2], sat[2] = inverse_bow(mp, u[4])
    return omega, delta, sat, tau_of(mp, xy, omega, delta)


# ----------------------------------------------------------------------------- rudder geometry
@njit
def weighing(kind, s):
    """f of (7.50): 0 = sat, 1 = tanh(2s), 2 = erf(2s)."""
    if kind == 0:
        return min(s, 1.0)
    if kind == 1:
        return math.tanh(2.0 * s)
    return math.erf(2.0 * s)


@njit
def continuity_weight(kind, f_end, s):
    """f rescaled so that f(1/γ_r) = 1 (Fig. 7.9 erratum), capped at 1."""
    return min(weighing(kind, s) / f_end, 1.0)


@njit
def equicost(px, py, a1x, a1y, a2x, a2y, winv, c_eps):
    """Unit e_l of the equicost line inside the wedge (7.42)-(7.44). Returns (ok, e_x, e_y)."""
    w11, w12, w22 = winv[0], winv[1], winv[2]
    nxs, nys, ss = np.empty(2), np.empty(2), np.empty(2)
    for j in range(2):
        ax, ay = (a1x, a1y) if j == 0 else (a2x, a2y)
        nx, ny = -ay, ax
        if nx * px + ny * py < 0.0:
            nx, ny = -nx, -ny
        c = nx * (w11 * nx + w12 * ny) + ny * (w12 * nx + w22 * ny)
        if c <= c_eps:
            return False, 0.0, 0.0
        nxs[j], nys[j], ss[j] = nx, ny, math.sqrt(c)
    gx, gy = nxs[0] / ss[0] - nxs[1] / ss[1], nys[0] / ss[0] - nys[1] / ss[1]
    ng = math.hypot(gx, gy)
    if ng == 0.0:
        return False, 0.0, 0.0
    ex, ey = -gy / ng, gx / ng
    if nxs[0] * ex + nys[0] * ey < 0.0:
        ex, ey = -ex, -ey
    return True, ex, ey


@njit
def restore_continuity(px, py, dx, dy, a1x, a1y, a2x, a2y, winv, c_eps, gamma_r, kind, f_end):
    """Δp = (f(γ/γ_r) − 1) p + f(γ/γ_r) δp (7.45)-(7.50); δp when degenerate. Returns (Δp_x, Δp_y, γ, f)."""
    ok, ex, ey = equicost(px, py, a1x, a1y, a2x, a2y, winv, c_eps)
    ndp = math.hypot(dx, dy)
    if not ok or ndp == 0.0:
        return dx, dy, np.nan, np.nan
    edx, edy = dx / ndp, dy / ndp                          # e_δ (7.45)
    det = ex * edy - ey * edx
    if abs(det) < 1e-12:
        return dx, dy, np.nan, np.nan
    c1 = (px * edy - py * edx) / det                       # [c1, c2] = [e_l | e_δ]⁻¹ p (7.46)
    c2 = (ex * py - ey * px) / det
    nb = math.hypot(px + dx - c1 * ex, py + dy - c1 * ey)  # b (7.48)
    if nb == 0.0:
        return dx, dy, np.nan, np.nan
    gamma = c2 / nb                                        # (7.49)
    s = continuity_weight(kind, f_end, max(gamma, 0.0) / gamma_r)
    return (s - 1.0) * px + s * dx, (s - 1.0) * py + s * dy, gamma, s


@njit
def sector_allocate(tau, Ap, G, k_cols, r0, sector, a_lo, a_hi, winv, c_eps, m, gamma_r, kind, f_end):
    """One sector-constrained unit (Sec. 7.3.6): u* = A⁺τ (7.19); if p = u*_k − r° is outside the
    sector D^b, the cheaper step to a boundary ray (7.31)/(7.35), J (7.41), then continuity (m ≥ 2).
    `sector` = [θ_lo, θ_hi]. Returns (u, γ, f) with γ, f NaN when continuity was not used."""
    n = Ap.shape[0]
    us = np.empty(n)
    for i in range(n):
        us[i] = Ap[i, 0] * tau[0] + Ap[i, 1] * tau[1] + Ap[i, 2] * tau[2]   # step 1 (7.19)
    kx, ky = k_cols[0], k_cols[1]
    px = us[kx] - r0[0]                                    # B-frame, p = u*_k − Π_kᵀ r° (erratum)
    py = us[ky] - r0[1]
    th = math.atan2(py, px)
    if (sector[0] <= th <= sector[1]) or (py == 0.0 and px <= 0.0):   # step 2: feasible
        return us, np.nan, np.nan
    # infeasible wedge: sector edge a1 on p's side, and the negative x-axis a2
    a1x, a1y = (a_hi[0], a_hi[1]) if th > sector[1] else (a_lo[0], a_lo[1])
    w11, w12, w22 = winv[0], winv[1], winv[2]
    land_eps = 1e-12 * (abs(px) + abs(py))
    found, on_axis = False, False
    best_j, dx, dy = 0.0, 0.0, 0.0
    for j in range(2):                                     # step 4: (7.31)/(7.35), J (7.41)
        ax, ay = (a1x, a1y) if j == 0 else (-1.0, 0.0)
        nx, ny = -ay, ax
        wx, wy = w11 * nx + w12 * ny, w12 * nx + w22 * ny
        c = nx * wx + ny * wy
        if c <= c_eps:                                     # null space parallel to the ray
            continue
        npr = nx * px + ny * py
        s = npr / c
        cx, cy = -wx * s, -wy * s
        if ax * (px + cx) + ay * (py + cy) >= -land_eps and (not found or npr * s < best_j):
            found, best_j, dx, dy, on_axis = True, npr * s, cx, cy, ay == 0.0
    gamma, weight = np.nan, np.nan
    if not found:                                          # apex, always feasible (step 8)
        dx, dy, on_axis = -px, -py, False
    elif m >= 2 and abs(a1y) > 1e-15:                      # steps 5-6 (collinear wedge: one line)
        dx, dy, gamma, weight = restore_continuity(px, py, dx, dy, a1x, a1y, -1.0, 0.0, winv, c_eps,
                                                   gamma_r, kind, f_end)
    u = np.empty(n)
    for i in range(n):
        u[i] = us[i] + G[i, 0] * dx + G[i, 1] * dy         # step 8: u = u* + G Δp
    if on_axis:                        # landed on the x-axis: p_y = 0 exactly, not ±1e-19
        u[ky] = r0[1]
    return u, gamma, weight


@njit
def rudder_allocate(tau, Ap1, G1, k1, Ap2, G2, k2, r0, sec1, sec2, lo1, hi1, lo2, hi2, winv1, winv2,
                    ceps1, ceps2, m1, m2, gamma_r, kind, f_end):
    """Cybership II (Sec. 7.4.2): one rudder free and the other at δ = 0, the smaller ‖u‖₂.
    Returns (u (5), 0 = port / 1 = starboard, γ, f of the chosen candidate)."""
    u1, g1, f1 = sector_allocate(tau, Ap1, G1, k1, r0, sec1, lo1, hi1, winv1, ceps1, m1, gamma_r, kind, f_end)
    u2, g2, f2 = sector_allocate(tau, Ap2, G2, k2, r0, sec2, lo2, hi2, winv2, ceps2, m2, gamma_r, kind, f_end)
    u = np.zeros(5)
    # the locked unit's lateral force is 0, so these are the 5-vector norms; ties keep u1
    if np.sum(u1 * u1) <= np.sum(u2 * u2):
        u[0], u[1], u[2], u[4] = u1[0], u1[1], u1[2], u1[3]
        return u, 0, g1, f1
    u[0], u[2], u[3], u[4] = u2[0], u2[1], u2[2], u2[3]
    return u, 1, g2, f2
