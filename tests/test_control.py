"""DP controller with acceleration feedback: the gain-synthesis, closed-loop pole, discrete-time, frequency-response,
sinusoidal-disturbance and heading-step criteria of docs/experiments.md (Ch. 6), and the controller's additions
(docs/theory/controller.md)."""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from sim.analysis.loops import (
    PI_SURGE_SWAY,
    closed_loop_matrix,
    discrete_loop_matrix,
    freq_response,
    h_2,
    h_inf,
    surge_loop,
    validate_gains,
)
from sim.config import load_vessel
from sim.dp.control import PRESETS, Controller, ControllerGains, preset, rot, synthesise
from sim.plant.vessel import vessel_matrices

M, D = vessel_matrices(load_vessel("cybership2"))
Z3 = np.zeros(3)


def test_gain_synthesis_criterion():
    """(6.1)-(6.4) through (5.55)-(5.64) reproduce the presets of docs/theory/controller.md §6 to 1e-9."""
    K = synthesise(preset("pid"), M, D)
    assert np.allclose(K.Kp, np.diag([37.152, 16.562, 1.7664]), rtol=1e-9, atol=1e-12)
    assert np.allclose(K.Kd, [[59.92, 0, 0], [0, 40.32, -0.1], [0, -0.1, 3.916]], rtol=1e-9, atol=1e-12)
    assert np.allclose(K.Ki, 0.02 * np.eye(3)) and not K.Ka.any()
    low, high = synthesise(preset("low"), M, D), synthesise(preset("high"), M, D)
    for K, kp, kd, ka in ((low, 25.8 * 1.78 * 1.44, 108.2176, 20.124), (high, 111.456, 183.76, 51.6)):
        assert K.Kp[0, 0] == pytest.approx(kp, rel=1e-9) and K.Kd[0, 0] == pytest.approx(kd, rel=1e-9)
        assert K.Ka[0, 0] == pytest.approx(ka, rel=1e-9)
        assert np.allclose(K.Kp[1:, 1:], synthesise(preset("pid"), M, D).Kp[1:, 1:])   # sway/yaw unchanged
    ch7 = synthesise(preset("ch7"), M, D)
    assert np.allclose(ch7.Kp, np.diag([0.5, 0.8, 0.5])) and np.allclose(ch7.Kd, np.diag([8, 6, 1]))
    assert not ch7.Ki.any()


def test_closed_loop_pole_criterion():
    ev = np.sort(np.linalg.eigvals(closed_loop_matrix(synthesise(preset("pid"), M, D), M, D, afb=False)).real)
    expected = [-1.2252, -1.1743, -0.8902, -0.7285, -0.6981, -0.6703, -0.0117, -0.0012, -0.0005]
    assert np.allclose(ev, expected, atol=1e-3)
    for name in PRESETS:
        rep = validate_gains(synthesise(preset(name), M, D), M, D, 0.04)
        assert rep["hurwitz"] and rep["max_real"] < 0 and rep["spectral_radius"] < 1.0, name


@pytest.mark.parametrize("h,gamma,t_f,stable", [
    (0.1, 2.0, 0.5, False), (0.1, 1.0, 0.1, False), (0.1, 1.0, 0.2, True), (0.1, 0.78, 0.05, True),
    (0.05, 2.0, 0.1, False), (0.05, 2.0, 0.2, True), (0.02, 2.0, 0.05, True)])
def test_discrete_time_matters(h, gamma, t_f, stable):
    """The discrete-time criterion (docs/theory/controller.md §5): measured v̇, one-sample delay, exact filter update."""
    g = ControllerGains(**{**PRESETS["pid"], "gamma_x": gamma, "t_f": t_f})
    K = synthesise(g, M, D)
    rho = np.abs(np.linalg.eigvals(discrete_loop_matrix(K, M, D, h))).max()
    assert (rho < 1.0 - 1e-9) == stable, rho
    if not stable:
        with pytest.raises(ValueError, match="spectral radius"):
            Controller(M, D, g, h=h)


def _table(t_f):
    out = {}
    for name in ("pid", "low", "high"):
        A, B, Cx, Ct = surge_loop(synthesise(preset(name).model_copy(update={"t_f": t_f}), M, D), M[0, 0], D[0, 0])
        out[name] = np.array([h_inf(A, B, Cx), h_inf(A, B, Ct), h_2(A, B, Cx), h_2(A, B, Ct)])
    return {k: v / out["pid"] for k, v in out.items()}, out["pid"]


def test_frequency_response_criterion_and_table_6_2():
    w = np.array([1e-4, 0.01, 0.1, 0.3, 1.0])
    base = None
    for name, gamma in (("pid", 0.0), ("low", 0.78), ("high", 2.0)):
        A, B, Cx, _ = surge_loop(synthesise(preset(name), M, D), M[0, 0], D[0, 0])
        mag = np.abs(freq_response(A, B, Cx, w))
        if base is None:
            base = mag
            continue
        r = mag / base
        assert r[2] == pytest.approx(1 / (1 + gamma), abs=0.005)           # 0.5618 / 0.3333 at 0.1 rad/s
        assert np.all(r[1:] <= 1 / (1 + gamma) + 0.02)                     # on [0.01, 1] rad/s
        assert r[0] >= 0.85                                                # integrator wins at 1e-4 rad/s
    norm, pid = _table(0.5)
    assert pid == pytest.approx([0.02692, 1.130, 0.01474, 1.193], rel=2e-3)   # PID absolutes
    assert norm["low"] == pytest.approx([0.562, 0.939, 0.548, 1.418], abs=0.02)
    assert norm["high"] == pytest.approx([0.333, 0.915, 0.321, 1.950], abs=0.02)
    thesis = {"low": (0.56, 0.95, 0.56), "high": (0.34, 0.92, 0.33)}          # Table 6.2, columns 1-3
    for k, v in thesis.items():
        assert norm[k][:3] == pytest.approx(v, abs=0.02)
    norm10, _ = _table(10.0)               # column 4 needs T_f ≈ 10 s (docs/theory/errata.md, Table 6.2)
    assert norm10["low"][3] == pytest.approx(1.30, abs=0.02) and norm10["high"][3] == pytest.approx(1.65, abs=0.02)


def _plant(h):
    Ac = np.zeros((6, 6))
    Ac[:3, 3:] = np.eye(3)
    Ac[3:, 3:] = -np.linalg.solve(M, D)
    Bc = np.vstack([np.zeros((3, 3)), np.linalg.inv(M)])
    E = expm(np.block([[Ac, Bc], [np.zeros((3, 9))]]) * h)
    return E[:6, :6], E[:6, 6:]


@pytest.mark.parametrize("name,amp_mm", [("pid", 2.675), ("low", 1.502), ("high", 0.891)])
def test_sinusoidal_disturbance_criterion(name, amp_mm):
    """w1 = 0.1 sin(0.1 t) N, ideal states (measured ν̇ for the AFB), ψ ≡ 0."""
    h = 0.05
    Ad, Bd = _plant(h)
    c = Controller(M, D, preset(name), h=h)
    x = np.zeros(6)
    tau = np.zeros(3)
    ts, xs = [], []
    for k in range(int(1500 / h)):
        t = k * h
        w = np.array([0.1 * math.sin(0.1 * t), 0.0, 0.0])
        nu_dot = np.linalg.solve(M, -D @ x[3:] + tau + w)
        tau = c.compute(x[:3], x[3:], nu_dot, Z3, Z3, Z3)
        c.advance(tau)
        x = Ad @ x + Bd @ (tau + w)        # w held over the step (ZOH)
        if t >= 700:
            ts.append(t)
            xs.append(x[0])
    t = np.array(ts)
    X = np.column_stack([np.sin(0.1 * t), np.cos(0.1 * t), np.ones_like(t), t - t.mean(), (t - t.mean()) ** 2])
    coef = np.linalg.lstsq(X, np.array(xs), rcond=None)[0]
    assert 1e3 * math.hypot(coef[0], coef[1]) == pytest.approx(amp_mm, rel=0.03)


def _heading_step(name, seconds, h=0.05):
    """The heading-step criterion: w = [0.2, 0.1, 0] N Earth-fixed, raw ψ_d = 90° from rest, true states (RK4 plant)."""
    c = Controller(M, D, preset(name), h=h)
    w_n = np.array([0.2, 0.1, 0.0])
    eta_d = np.array([0.0, 0.0, math.pi / 2])
    Minv = np.linalg.inv(M)

    def f(x, tau):
        R = rot(x[2])
        return np.r_[R @ x[3:], Minv @ (-D @ x[3:] + tau + R.T @ w_n)]
    x = np.zeros(6)
    tau = np.zeros(3)
    r_peak = 0.0
    for k in range(int(round(seconds / h))):
        nu_dot = f(x, tau)[3:] if k else np.zeros(3)      # measured ν̇ under the force last applied
        tau = c.compute(x[:3], x[3:], nu_dot, eta_d, Z3, Z3)
        c.advance(tau)
        k1 = f(x, tau)
        k2 = f(x + 0.5 * h * k1, tau)
        k3 = f(x + 0.5 * h * k2, tau)
        k4 = f(x + h * k3, tau)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        r_peak = max(r_peak, abs(x[5]))
    return c, x, tau, r_peak


def _extrapolate(c, x, t_more):
    """Exact LTI continuation of the error dynamics at ψ = ψ_d (A_c of (5.50), E = [0; 0; M⁻¹; B_M])."""
    K = c.K
    R = rot(math.pi / 2)
    w_b = R.T @ np.array([0.2, 0.1, 0.0])
    eta_e = x[:3] - np.array([0.0, 0.0, math.pi / 2])
    z0 = np.r_[R.T @ c.state.xi, R.T @ eta_e, x[3:], c.state.af]
    A = closed_loop_matrix(K, M, D)
    Minv = np.linalg.inv(M)
    E = np.r_[np.zeros(6), Minv @ w_b, (1 / K.t_f) * PI_SURGE_SWAY @ Minv @ w_b]
    z_ss = -np.linalg.solve(A, E)
    z = z_ss + expm(A * t_more) @ (z0 - z_ss)
    tau = -K.Ki @ z[:3] - K.Kp @ z[3:6] - K.Kd @ z[6:9] - K.Ka @ z[9:]
    return z, tau


def _heading_step_1800(name):
    return _heading_step(name, 1800.0)


@pytest.fixture(scope="module")
def heading_steps():
    """The two 1800 s runs, one per core (each ~15 s on a slow machine)."""
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(2) as ex:
        return dict(zip(("pid", "high"), ex.map(_heading_step_1800, ("pid", "high"))))


@pytest.mark.parametrize("name", ["pid", "high"])
def test_heading_step_criterion_with_an_earth_fixed_disturbance(heading_steps, name):
    c, x, tau, r_peak = heading_steps[name]
    assert math.degrees(r_peak) == pytest.approx(26.7, rel=0.10)
    north_err_mm = 1e3 * abs(x[0])
    if name == "pid":
        assert north_err_mm == pytest.approx(1.4, abs=0.3)     # the slow surge/North integrator
    assert north_err_mm < 3.0 and abs(x[2] - math.pi / 2) < 1e-4
    z, tau_end = _extrapolate(c, x, 20000.0 - 1800.0)
    assert np.linalg.norm(z[3:6]) < 1e-3                        # |η − η_d| < 1 mm after 20 000 s
    assert tau_end == pytest.approx([-0.1, 0.2, 0.0], abs=1e-3)  # τ → −Rᵀ(ψ_d) w


def test_position_error_gives_a_restoring_force_in_body_axes():
    c = Controller(M, D, preset("pid"))
    tau = c.compute(np.array([0.1, 0.0, math.pi / 2]), Z3, Z3, np.array([0, 0, math.pi / 2]), Z3, Z3)
    # 0.1 m North of the setpoint while heading East: the restoring force points South, which is
    # starboard (+y body) at ψ = 90°; gains act in body axes (5.16)-(5.18)
    assert tau[1] == pytest.approx(0.1 * 16.562, rel=1e-9) and abs(tau[0]) < 1e-9


def test_anti_windup_keeps_the_integral_bounded_when_thrust_saturates():
    g = preset("default")

    def run(t_aw):
        c = Controller(M, D, g.model_copy(update={"t_aw": t_aw}), capacity=np.array([6.7, 1.5, 1.2]))
        Ad, Bd = _plant(0.04)
        x = np.zeros(6)
        for _ in range(int(60 / 0.04)):
            tau = c.compute(x[:3], x[3:], Z3, np.array([2.0, 0.0, 0.0]), Z3, Z3)
            sat = np.clip(tau, -0.3, 0.3)            # what the thrusters can give
            c.advance(sat)
            x = Ad @ x + Bd @ sat
        return abs(c.integral_force(0.0)[0])
    with_aw, without = run(10.0), run(1000.0)
    assert with_aw < 0.5 * without
    assert without <= 0.5 * 6.7 + 1e-9                      # clamp to 50 % of capacity


def test_the_integral_clamp_holds_with_a_coupled_ki_and_a_wound_up_integral_unwinds():
    """On a hull with sway-yaw coupling K_i is not diagonal (the supply vessel's: K_i,23 = -3.9e3, K_i,32 =
    -1.6e3 beside K_i,33 = 3.9e5). Setting the integral force must give exactly that force (the clamp's limit),
    and a wound-up yaw integral against a heading error must then shrink (it was pinned at the limit)."""
    from sim.dp.sizing import froude_ratio
    v = load_vessel("supply")
    Ms, Ds = vessel_matrices(v)
    cap = np.array([5.6e5, 4.3e5, 1.29e7])
    c = Controller(Ms, Ds, preset("default"), capacity=cap)
    Ki = c.K.Ki
    assert Ki[1, 2] != 0.0 and Ki[2, 1] != 0.0 and froude_ratio(v) > 60
    lim = 0.5 * cap
    want = np.array([0.3, 1.4, -1.2]) * lim          # beyond the limit on sway and yaw
    c.set_integral_force(want, psi=0.4)
    np.testing.assert_allclose(c.integral_force(0.4), np.clip(want, -lim, lim), rtol=1e-12)
    # a heading error of -0.17 rad (ψ̂ below ψ_d): ξ̇_ψ = e_ψ < 0, so the yaw integral force -K_i ξ must rise
    f0 = c.integral_force(0.4)[2]
    for _ in range(100):
        c.compute(np.array([0.0, 0.0, 0.4 - 0.17]), Z3, Z3, np.array([0.0, 0.0, 0.4]), Z3, Z3)
        c.advance(None)
    assert c.integral_force(0.4 - 0.17)[2] > f0 + 0.01 * lim[2]


def test_ki_change_is_bumpless_and_gain_errors_name_the_field():
    c = Controller(M, D, preset("default"), capacity=np.array([6.7, 1.5, 1.2]))
    c.set_integral_force(np.array([0.4, -0.2, 0.05]), psi=0.7)
    f0 = c.integral_force(0.7)
    c.set_gains({"kibar_x": 0.02, "kibar_y": 0.01}, psi=0.7)
    assert np.allclose(c.integral_force(0.7), f0, atol=1e-12)
    with pytest.raises(ValueError, match=r"omega_x.*allowed range \[0.05, 3\]|omega_x"):
        c.set_gains({"omega_x": 7.0})
    with pytest.raises(ValueError):
        c.set_gains({"t_f": float("inf")})
