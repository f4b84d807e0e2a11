"""Rudder-assisted allocation against the properties and reference numbers of docs/theory/allocation.md §7-§8,
including continuity across sector boundaries."""
import math

import daqp
import numpy as np
import pytest

from sim.config import load_vessel, with_thruster
from sim.dp.allocation import make_allocator
from sim.dp.allocation.base import configuration_matrix
from sim.dp.allocation.rudder import SectorAllocator

V = load_vessel("cybership2")
B = configuration_matrix(V)
R0 = (1.5e-3, 0.0)
A32 = math.radians(32.0)
SCALE = np.array([0.3, 0.3, 0.1])          # random τ: |X|, |Y| ≤ 0.3 N, |N| ≤ 0.1 N·m


def synthetic(gamma_r=0.3, weighing="sat", r0=R0):
    """The synthetic m = 2 case of docs/theory/allocation.md §7: full 5-variable CS2, unit 2 with a symmetric ±32°
    sector, unit 1 free."""
    return SectorAllocator(B, (2, 3), -A32, A32, r0, gamma_r, weighing)


def rand_tau(rng, k):
    return rng.uniform(-1, 1, (k, 3)) * SCALE


def in_sector(u2, lo, hi, r0=R0, tol=1e-9):
    px, py = u2[0] - r0[0], u2[1] - r0[1]
    if abs(py) <= tol:
        return True
    th = math.atan2(py, px)
    return lo - tol <= th <= hi + tol


# ----------------------------------------------------------------- exactness, feasibility, identity

def test_exact_force_balance():
    rng = np.random.default_rng(1)
    rud, syn = make_allocator("rudder", V), synthetic()
    for tau in rand_tau(rng, 2000):
        tol = 1e-12 * max(1.0, np.abs(tau).max())
        assert np.abs(B @ rud.allocate_forces(tau) - tau).max() <= tol
        assert np.abs(B @ syn.allocate(tau) - tau).max() <= tol


def test_feasible_one_rudder_inward_only():
    rng = np.random.default_rng(2)
    for alpha in (10.0, 20.0, 32.0):
        rud = make_allocator("rudder", V, alpha_max_deg=alpha)
        a = math.radians(alpha)
        for tau in rand_tau(rng, 1000):
            u = rud.allocate_forces(tau)
            assert u[1] <= 0.0 <= u[3]                       # port pushes to port, stbd to starboard
            assert u[1] == 0.0 or u[3] == 0.0                # one rudder at a time
            assert in_sector(u[0:2], -a, 0.0) and in_sector(u[2:4], 0.0, a)
            for fx, fy in (u[0:2], u[2:4]):                  # lateral only with F_x > r°_x (Sec. 7.3.3)
                assert abs(fy) <= math.tan(a) * max(fx - R0[0], 0.0) + 1e-12


def test_feasible_unconstrained_solution_is_returned():
    rng = np.random.default_rng(3)
    syn = synthetic()
    hits = 0
    for tau in rand_tau(rng, 2000):
        us = syn.Ap @ tau
        if syn.contains(us[2] - R0[0], us[3] - R0[1]):
            hits += 1
            assert np.allclose(syn.allocate(tau), us, rtol=0, atol=1e-16)
    assert hits > 100


# ----------------------------------------------------------------- optimality

def test_m1_minimal_over_feasible_null_space_line():
    # Each CS2 candidate has m = 1: scan u* + Nσ and find the smallest feasible |σ|.
    rng = np.random.default_rng(4)
    rud = make_allocator("rudder", V, alpha_max_deg=32.0)
    sigma = np.linspace(-12, 12, 120001)                     # step 2e-4
    checked = 0
    for tau in rand_tau(rng, 60):
        for _, sub in rud.candidates:
            us = sub.Ap @ tau
            line = us[None, :] + sigma[:, None] * sub.N[:, 0][None, :]
            kx, ky = sub.k_cols
            px, py = line[:, kx] - R0[0], line[:, ky] - R0[1]
            th = np.arctan2(py, px)
            ok = ((th >= sub.lo) & (th <= sub.hi)) | ((np.abs(py) < 1e-12) & (px <= 0))
            u = sub.allocate(tau)
            feasible = list(np.abs(sigma[ok]))
            # The x-axis (p_y = 0) is a single point of the line: add its crossing exactly.
            feasible.append(abs((R0[1] - us[ky]) / sub.N[ky, 0]))
            best = min(feasible)
            assert abs(np.linalg.norm(u - us) - best) <= 2.1e-4
            checked += 1
    assert checked == 120


def _ray_qp(sub, tau, a):
    """min ‖u‖² s.t. A u = τ, u_k − r° on the ray a (a⊥ᵀp = 0, aᵀp ≥ 0)."""
    kx, ky = sub.k_cols
    n = sub.n
    g = np.zeros((2, n))
    g[0, kx], g[0, ky] = -a[1], a[0]
    g[1, kx], g[1, ky] = a[0], a[1]
    A = np.vstack([B, g])
    r = np.array(R0)
    off = np.array([-a[1] * r[0] + a[0] * r[1], a[0] * r[0] + a[1] * r[1]])
    bu = np.concatenate([tau, [off[0], 1e30]])
    bl = np.concatenate([tau, off])
    x, fval, flag, _ = daqp.solve(2 * np.eye(n), np.zeros(n), A, bu, bl, np.array([5, 5, 5, 5, 0], np.int32))
    return np.array(x), flag


def test_m2_with_f_one_matches_qp_on_best_ray():
    # f ≡ 1 (γ_r → 0): the thesis' step is the global 2-norm optimum over D_k.
    rng = np.random.default_rng(5)
    syn = synthetic(gamma_r=1e-12)
    rays = [(math.cos(A32), math.sin(A32)), (math.cos(A32), -math.sin(A32)), (-1.0, 0.0)]
    compared = 0
    for tau in rand_tau(rng, 400):
        us = syn.Ap @ tau
        if syn.contains(us[2] - R0[0], us[3] - R0[1]):
            continue
        sols = [_ray_qp(syn, tau, a) for a in rays]
        best = min((x for x, flag in sols if flag >= 1), key=lambda x: x @ x)
        u = syn.allocate(tau)
        assert u @ u == pytest.approx(best @ best, rel=1e-9, abs=1e-15)
        assert np.allclose(u, best, atol=1e-7)
        compared += 1
    assert compared > 150


# ----------------------------------------------------------------- continuity

def lipschitz(f, paths, steps):
    """Largest |Δu|∞ / |Δτ|₂ along straight τ paths sampled with `steps` steps."""
    worst = 0.0
    for a, b in paths:
        t = a + (b - a) * np.linspace(0, 1, steps + 1)[:, None]
        u = np.array([f(x) for x in t])
        du = np.abs(np.diff(u, axis=0)).max(axis=1)
        worst = max(worst, float((du / np.linalg.norm(b - a) * steps).max()))
    return worst


def test_cs2_command_is_continuous_across_sector_boundaries():
    rng = np.random.default_rng(6)
    paths = [(x, y) for x, y in zip(rand_tau(rng, 40), rand_tau(rng, 40))]
    rud = make_allocator("rudder", V, alpha_max_deg=32.0)
    coarse = lipschitz(rud.allocate_forces, paths, 50)
    fine = lipschitz(rud.allocate_forces, paths, 400)
    # A jump would make the slope grow with the refinement factor (8×); continuity keeps it flat.
    assert fine <= 1.05 * coarse
    assert fine < 10.0                                        # largest |Δu|/|Δτ| = 6.49 (docs/decisions.md)


def test_m2_continuity_needs_gamma_r():
    rng = np.random.default_rng(7)
    paths = [(x, y) for x, y in zip(rand_tau(rng, 40), rand_tau(rng, 40))]
    smooth = synthetic(gamma_r=0.3)
    assert lipschitz(smooth.allocate, paths, 400) <= 1.05 * lipschitz(smooth.allocate, paths, 50)
    optimal = synthetic(gamma_r=1e-9)                        # negative test: the optimal map jumps
    assert lipschitz(optimal.allocate, paths, 400) > 4.0 * lipschitz(optimal.allocate, paths, 50)


# ----------------------------------------------------------------- anti-chatter

def rudder_angles_under_noise(r0_x, tau0=(0.0, 0.0, 0.0), k=4000, seed=8):
    rng = np.random.default_rng(seed)
    rud = make_allocator("rudder", V, alpha_max_deg=32.0, r0_x=r0_x)
    return np.array([rud.allocate(np.asarray(tau0) + rng.normal(0, 1e-4, 3)).delta for _ in range(k)])


def test_translation_removes_rudder_chatter():
    # σ = 1e-4 noise on τ_c around zero; fractions per rudder sample, as the reference simulation counts them.
    d = np.degrees(np.abs(rudder_angles_under_noise(1.5e-3)))
    assert (d == 0).mean() >= 0.95 and d.max() < 8.0         # reference: 98 %, max 5.2°
    d0 = np.degrees(np.abs(rudder_angles_under_noise(0.0)))
    assert (d0 > 0).mean() >= 0.4 and (d0 > 30).mean() >= 0.4   # reference: 49 %, 46 % > 30°


def test_sector_edge_rises_continuously_with_surge():
    # On the translated edge, β = atan(tan α (1 − r°_x / F_x)).
    rud = make_allocator("rudder", V, alpha_max_deg=32.0)
    sub = rud.candidates[1][1]
    for fx in (0.002, 0.005, 0.02, 0.2):
        # τ whose starboard unit lands on the upper edge: allocate a τ with far too much sway.
        target = np.array([R0[0] + fx, fx * 5.0])
        tau = np.linalg.lstsq(sub.Ap[[1, 2]], target, rcond=None)[0]
        u = sub.allocate(tau)
        beta = math.atan2(u[2], u[1])
        assert beta == pytest.approx(math.atan(math.tan(A32) * (1 - R0[0] / u[1])), abs=1e-9)


def test_no_chatter_with_noise_on_boundaries():
    # τ on the candidate switch (no stern sway wanted) and on a sector edge, plus σ = 1e-4 noise:
    # the command moves in proportion to the noise, never between zero and full rudder.
    rud = make_allocator("rudder", V, alpha_max_deg=32.0)
    sub = rud.candidates[1][1]
    edge = R0[0] + 0.1 * np.array([math.cos(A32), math.sin(A32)])
    tau_edge = np.linalg.lstsq(sub.Ap[[1, 2]], edge, rcond=None)[0]
    rng = np.random.default_rng(9)
    for tau0 in (np.array([0.2, 0.0, 0.0]), np.array([0.2, 0.05, 0.027]), tau_edge):
        u0 = rud.allocate_forces(tau0)
        for _ in range(1000):
            n = rng.normal(0, 1e-4, 3)
            assert np.abs(rud.allocate_forces(tau0 + n) - u0).max() <= 10.0 * np.linalg.norm(n)


# ----------------------------------------------------------------- homogeneity and symmetry

def test_homogeneous_without_translation():
    rng = np.random.default_rng(10)
    rud = make_allocator("rudder", V, alpha_max_deg=32.0, r0_x=0.0)
    for tau in rand_tau(rng, 300):
        c = rng.uniform(0.1, 10)
        assert np.allclose(rud.allocate_forces(c * tau), c * rud.allocate_forces(tau), rtol=1e-10, atol=1e-15)


def test_mirror_swaps_port_and_starboard():
    rud = make_allocator("rudder", V, alpha_max_deg=32.0)
    u = rud.allocate_forces(np.array([0.0, -0.24, 0.0]))
    assert u == pytest.approx([0.1449, -0.0896, -0.1449, 0.0, -0.1504], abs=1e-4)
    rng = np.random.default_rng(12)
    mirror = np.array([1.0, -1.0, -1.0])
    for tau in rand_tau(rng, 300):
        a, b = rud.allocate_forces(tau), rud.allocate_forces(mirror * tau)
        assert np.allclose(b, [a[2], -a[3], a[0], -a[1], -a[4]], atol=1e-12)


# ----------------------------------------------------------------- equicost line

def test_equicost_line_and_continuity_numbers():
    syn = synthetic()
    w11, w12, w22 = syn.winv
    assert (w11, w12, w22) == pytest.approx((0.4918, -0.0367, 0.5027), abs=1e-4)
    a1, a2 = (math.cos(A32), math.sin(A32)), (-1.0, 0.0)
    # (7.42)-(7.44): L from both rays, θ from the quadratic, root inside the wedge (32°, 180°).
    winv = np.array([[w11, w12], [w12, w22]])
    L = np.zeros((2, 2))
    for a, sgn in ((a1, 1), (a2, -1)):
        n = np.array([-a[1], a[0]])
        L += sgn * np.outer(n, n) / (n @ winv @ n)
    q = L[0, 1] / L[1, 1]
    roots = [math.degrees(math.atan(-q + s * math.sqrt(q * q - L[0, 0] / L[1, 1]))) + j * 180
             for s in (1, -1) for j in (0, 1)]
    theta = [r for r in roots if 32 < r < 180]
    assert theta == [pytest.approx(108.88, abs=0.01)]
    p = syn.Ap @ np.array([0.0, 0.3, -0.1])
    ex, ey = syn._equicost(p[2] - R0[0], p[3] - R0[1], a1, a2)
    assert math.degrees(math.atan2(ey, ex)) == pytest.approx(theta[0], abs=1e-9)

    u = syn.allocate(np.array([0.0, 0.3, -0.1]))
    assert syn.gamma == pytest.approx(0.625, abs=1e-3) and syn.weight == 1.0
    assert u == pytest.approx([-0.05864, 0.19392, 0.05864, 0.03571, 0.07037], abs=1e-5)
    u = syn.allocate(np.array([-0.05, 0.3, -0.02]))
    assert syn.gamma == pytest.approx(0.149, abs=1e-3) and syn.weight == pytest.approx(0.495, abs=1e-3)
    assert u == pytest.approx([-0.03901, 0.15676, -0.01099, 0.0, 0.14324], abs=1e-5)


@pytest.mark.parametrize("weighing", ["tanh", "erf"])
def test_weighing_functions_are_rescaled_to_reach_one(weighing):
    # Fig. 7.9 erratum: f(1/γ_r) = 1, so the boundary point is reached exactly (no jump at ∂D_k).
    syn = synthetic(weighing=weighing)
    assert syn.f(1 / 0.3) == 1.0 and 0 < syn.f(1.0) < 1.0
    assert syn.f(0.0) == 0.0


# ----------------------------------------------------------------- static vectors (docs/theory/allocation.md §7)

STATIC = {  # α_max: (u, ω with inverse c, δ₂ [deg], P_main/P₀, P_bow/P₀)
    0: ([-0.7456, 0, 0.7456, 0, 0.2400], [-12.151, 14.119, 36.116], 0.0, 1.0, 1.0),
    10: ([-0.3424, 0, 0.3424, 0.0601, 0.1799], [-8.235, 9.734, 31.267], 9.67, 0.328, 0.649),
    20: ([-0.2177, 0, 0.2177, 0.0787, 0.1613], [-6.566, 8.158, 29.607], 21.48, 0.193, 0.551),
    32: ([-0.1449, 0, 0.1449, 0.0896, 0.1504], [-5.356, 7.552, 28.592], 36.51, 0.153, 0.496),
}
TAU_STEP = np.array([0.0, 0.24, 0.0])


@pytest.mark.parametrize("alpha", sorted(STATIC))
def test_static_vectors_at_the_step(alpha):
    u_ref, w_ref, d_ref, pm, pb = STATIC[alpha]
    ref0 = STATIC[0][1]
    rud = make_allocator("rudder", V, alpha_max_deg=alpha, inverse="c")   # the reference used variant c
    cmd = rud.allocate(TAU_STEP)
    assert rud.last_forces == pytest.approx(u_ref, abs=1e-4)
    assert cmd.omega == pytest.approx(w_ref, abs=1.5e-3)
    assert math.degrees(cmd.delta[1]) == pytest.approx(d_ref, abs=0.01) and cmd.delta[0] == 0.0
    assert max(abs(cmd.omega[:2])) ** 3 / ref0[1] ** 3 == pytest.approx(pm, abs=1e-3)
    assert abs(cmd.omega[2]) ** 3 / ref0[2] ** 3 == pytest.approx(pb, abs=1e-3)
    # The exact inverse changes the ratios by ≤ 0.002 (docs/theory/allocation.md §7, sensitivity).
    ex = make_allocator("rudder", V, alpha_max_deg=alpha).allocate(TAU_STEP)
    assert max(abs(ex.omega[:2])) ** 3 / ref0[1] ** 3 == pytest.approx(pm, abs=2e-3)
    assert ex.tau == pytest.approx(TAU_STEP, abs=1e-12)


def test_before_the_sector_step():
    sub = make_allocator("rudder", V).candidates[1][1]
    assert sub.Ap @ TAU_STEP == pytest.approx([0.0013, -0.0013, 0.1114, 0.1286], abs=1e-4)
    assert sub.N[:, 0] * np.sign(sub.N[1, 0]) == pytest.approx([-0.6994, 0.6994, -0.1043, 0.1043], abs=1e-4)
    w11, w12, w22 = sub.winv
    assert (w11, w12, w22) == pytest.approx((0.4891, -0.0729, 0.0109), abs=1e-4)


def test_printed_bow_position():
    v = with_thruster(V, "bow", position=(1.14, 0.0))
    r0 = make_allocator("rudder", v, alpha_max_deg=0.0, inverse="c")
    c0 = r0.allocate(TAU_STEP)
    assert r0.last_forces == pytest.approx([-1.824, 0, 1.824, 0, 0.24], abs=1e-3)
    assert c0.omega[1] == pytest.approx(22.084, abs=1e-3)
    c32 = make_allocator("rudder", v, alpha_max_deg=32.0, inverse="c").allocate(TAU_STEP)
    assert max(abs(c32.omega[:2])) ** 3 / c0.omega[1] ** 3 == pytest.approx(0.077, abs=1e-3)
    assert (c32.omega[2] / c0.omega[2]) ** 3 == pytest.approx(0.259, abs=1e-3)


def test_symmetric_sector_mode():
    rud = make_allocator("rudder", V, alpha_max_deg=32.0, sector="symmetric")
    rng = np.random.default_rng(13)
    outward = 0
    for tau in rand_tau(rng, 500):
        u = rud.allocate_forces(tau)
        assert in_sector(u[0:2], -A32, A32) and in_sector(u[2:4], -A32, A32)
        assert u[1] == 0.0 or u[3] == 0.0
        outward += u[1] > 1e-9 or u[3] < -1e-9
    assert outward > 0                                         # outward deflection now allowed
