"""Observer B and the position-only variant (docs/theory/observer.md; sim/dp/observer.py)."""
import math

import numpy as np
import pytest

from sim.config import load_vessel
from sim.dp.modes import DPSystem
from sim.dp.observer import (
    NX,
    Observer,
    ObserverGains,
    build_observer,
    h_desired,
    make_observer,
    position_only_gains,
    rot,
    tune,
    vessel_matrices,
    wave_block,
)
from sim.interfaces import Measurements
from sim.simulation import Simulation

V = load_vessel("cybership2")
M, D = vessel_matrices(V)
W0 = 2 * math.pi / 0.75
QUIET = {"sensors": {"position": {"noise": 0.0}, "heading": {"noise_deg": 0.0},
                     "imu": {"accel_noise": 0.0, "gyro_noise": 0.0}}}


def test_vessel_matrices_are_table_e1():
    assert np.allclose(M, np.diag([25.8, 33.8, 2.76]))
    assert np.allclose(D, [[2, 0, 0], [0, 7, 0.1], [0, 0.1, 0.5]])


def _notch_structure(g, omega_c, s):
    """y → η̂ of one DOF: p_w (4) and η with ỹ = y − C̄ p_w − η, k11 and k21 = ω_c (4.105)."""
    A = np.zeros((5, 5))
    A[:4, :4] = wave_block(g.omega, 0.1)
    c = np.array([1.0, 0, 0, 0, 1.0])
    K = np.r_[g.k11, omega_c]
    Acl = A - np.outer(K, c)
    return np.linalg.solve(s * np.eye(5) - Acl, K)[4]


def test_tuning_reproduces_h_d_and_the_42_62_dB_notch():
    """docs/theory/observer.md §4: δ = 10, ζ = 0.1, ω_c = 1.1ω, p = 2 gives −42.62 dB at ω (−40 notch, −2.62 LP)."""
    wc = 1.1 * W0
    g = tune(0.75, 10.0, 0.1, wc)
    assert g.omega == pytest.approx(8.37758, rel=1e-5)
    depth = 20 * math.log10(abs(_notch_structure(g, wc, 1j * W0)))
    assert depth == pytest.approx(-42.62, abs=0.005)
    assert 20 * math.log10(wc / math.hypot(W0, wc)) == pytest.approx(-2.62, abs=0.005)
    for w in (0.01 * W0, 0.3 * W0, 0.9 * W0, 1.5 * W0, 4 * W0):
        assert _notch_structure(g, wc, 1j * w) == pytest.approx(h_desired(1j * w, W0, 0.1, 10.0, wc), rel=1e-9)


def test_printed_4_108_without_the_factor_2_misses_the_notch():
    """The decision to correct (4.108) matters: the printed row 3 gives a different filter."""
    a, b, d, wc = W0 ** 2, 0.2 * W0, 10.0, 1.1 * W0
    L = np.array([[1, 0, 0, 0], [2 * b, 1, 0, 0], [a + b * b, b, 0, 1], [b, 1, -1, 0]], float)
    c_printed = np.array([2 * b * (d - 1), b * b * (d * d - 1) + 2 * b * (d - 1) * wc,
                          a * b * (d - 1) + b * b * (d * d - 1) * wc, 2 * b * (d - 1) * wc])
    g = tune(0.75, 10.0, 0.1, wc)
    bad = type(g)(g.omega, wc, np.linalg.solve(L, c_printed), g.k53)
    assert abs(20 * math.log10(abs(_notch_structure(bad, wc, 1j * W0))) + 42.62) > 1.0


def test_acceleration_notch_k53_is_the_pure_notch():
    """K53 = L⁻¹c with ω_c = 0: ỹ3/y3 = ((s²+βs+α)/(s²+δβs+α))² (docs/theory/observer.md §4, [D])."""
    g = tune(0.75, 10.0, 0.1, 1.1 * W0)
    Acl = wave_block(W0, 0.1) - np.outer(g.k53, [1.0, 0, 0, 0])
    a, b = W0 ** 2, 0.2 * W0
    for w in (0.1 * W0, W0, 2 * W0):
        s = 1j * w
        h = 1.0 - np.array([1.0, 0, 0, 0]) @ np.linalg.solve(s * np.eye(4) - Acl, g.k53)
        assert h == pytest.approx(((s * s + b * s + a) / (s * s + 10 * b * s + a)) ** 2, rel=1e-9)


def _y1_to_eta(g, i, w):
    A, Bu, _, _ = build_observer(M, D, g)
    return np.linalg.solve(1j * w * np.eye(NX) - A, Bu[:, i])[12 + i]


@pytest.mark.parametrize("gains", [position_only_gains(cutoff_ratio=1.1), ObserverGains(cutoff_ratio=1.1)])
def test_full_observer_keeps_the_notch_depth_with_the_lf_loop_on(gains):
    """With K31, K61 and the model in the loop the depth at ω stays −42.6 dB (docs/theory/observer.md §4)."""
    for i in range(3):
        assert 20 * math.log10(abs(_y1_to_eta(gains, i, W0))) == pytest.approx(-42.62, abs=0.2)
        assert abs(_y1_to_eta(gains, i, 1e-3)) == pytest.approx(1.0, abs=0.01)   # unity at DC


@pytest.mark.parametrize("kind", ["b", "position_only"])
def test_error_dynamics_are_hurwitz_for_the_defaults(kind):
    obs = make_observer(kind, V)
    st = obs.stability(r_max=math.radians(60))
    assert st["hurwitz"] and st["max_real"] < 0
    for wf in (True, False):
        A, *_ = build_observer(M, D, obs.gains.model_copy(update={"wave_filter": wf}))
        assert np.linalg.eigvals(A).real.max() < 0


def test_north_and_east_gains_are_equal_property_4_1():
    _, Bu, _, _ = build_observer(M, D, ObserverGains())
    # columns: y1_N, y1_E; rows p_w N (0:4) vs p_w E (4:8), η N/E, b N/E
    assert np.allclose(Bu[0:4, 0], Bu[4:8, 1]) and np.allclose(Bu[12, 0], Bu[13, 1])
    assert Bu[15, 0] == pytest.approx(Bu[16, 1])


def _meas(t, pos, psi, acc=(0.0, 0.0), r=0.0, pos_ok=True):
    return Measurements(t=t, position=np.asarray(pos, float), position_valid=pos_ok, position_new=True,
                        heading=psi, heading_valid=True, heading_new=True,
                        accel=np.array([acc[0], acc[1], -9.81]), accel_comp=np.array([acc[0], acc[1], 0.0]),
                        gyro=np.array([0.0, 0.0, r]), imu_valid=True)


def test_estimates_rotate_with_the_scene():
    """The observer is rotation-invariant (T(ψ) structure, Property 4.1): rotating the whole
    measured scene by 90° rotates the estimates."""
    rng = np.random.default_rng(3)
    a, b = Observer(V), Observer(V)
    Rq = rot(math.pi / 2)[:2, :2]
    tau = np.array([0.3, -0.1, 0.02])
    for k in range(500):
        p = np.array([0.01 * math.sin(0.05 * k), 0.002 * k * 0.04]) + 0.005 * rng.standard_normal(2)
        psi = 0.02 * math.sin(0.03 * k)
        acc = 0.01 * rng.standard_normal(2)
        ea = a.update(_meas(0.04 * k, p, psi, acc), tau, 0.04)
        eb = b.update(_meas(0.04 * k, Rq @ p, psi + math.pi / 2, acc), tau, 0.04)
    assert np.allclose(eb.eta[:2], Rq @ ea.eta[:2], atol=1e-9)
    assert eb.eta[2] == pytest.approx(ea.eta[2] + math.pi / 2, abs=1e-9)
    assert np.allclose(eb.nu, ea.nu, atol=1e-9) and np.allclose(eb.bias[:2], Rq @ ea.bias[:2], atol=1e-9)


def _run_with_dp(scenario, seconds, seed=1, observer=None, events=(), **over):
    sim = Simulation.from_scenario(scenario, seed=seed, **over)
    dp = DPSystem(sim.vessel, sim.scenario)
    if observer:
        dp.set_gains("observer", observer)
    sim.gnc = dp
    rows = []
    events = sorted(events)
    for _k in range(int(round(seconds / sim.control_period))):
        while events and events[0][0] <= sim.t + 1e-9:
            events.pop(0)[1](sim, dp)
        for _ in range(sim.control_every):
            sim.step()
        e = dp.estimate
        rows.append((sim.t, *sim.eta, *sim.eta_wf, *e.eta, e.dead_reckoning_s, *dp.tau_cmd))
    return sim, dp, np.array(rows)


@pytest.mark.parametrize("kind", ["b", "position_only"])
def test_calm_water_estimate_converges_below_the_sensor_noise(kind):
    sim, dp, a = _run_with_dp("calm", 90.0, control={"observer": kind})
    s = a[:, 0] > 20.0
    err = a[s, 7:10] - a[s, 1:4]
    err[:, 2] = (err[:, 2] + math.pi) % (2 * math.pi) - math.pi
    noise = np.array([0.01, 0.01, math.radians(0.2)])           # scenario sensor noise (1σ)
    assert np.all(err.std(0) < 0.5 * noise), err.std(0)
    assert np.all(np.abs(err.mean(0)) < 0.3 * noise)


def band_var(x, h, lo, hi):
    """Variance of x in the band [lo, hi] rad/s (periodogram)."""
    x = np.asarray(x) - np.mean(x)
    X = np.fft.rfft(x)
    w = 2 * math.pi * np.fft.rfftfreq(len(x), h)
    sel = (w >= lo) & (w <= hi)
    return 2.0 * np.sum(np.abs(X[sel]) ** 2) / len(x) ** 2


def test_ch6_sea_state_lf_estimate_carries_little_wf_variance():
    """thesis-ch6 (H_s = 2 cm, T_p = 0.75 s), DP on, sensors with their noise: the LF North
    estimate's content in the wave band [0.5, 3]·ω_p is < 20 % of the WF North motion's variance."""
    sim, dp, a = _run_with_dp("thesis-ch6", 120.0, control={"controller_preset": "pid"})
    s = a[:, 0] > 30.0
    h = sim.control_period
    wf = np.var(a[s, 4])
    assert wf > (1e-3) ** 2                                     # there is WF motion to filter
    frac = band_var(a[s, 7], h, 0.5 * W0, 3 * W0) / wf
    assert frac < 0.2, frac
    # with the wave filter off the estimate follows the waves
    _, _, b = _run_with_dp("thesis-ch6", 120.0, control={"controller_preset": "pid"},
                           observer={"wave_filter": False})
    frac_off = band_var(b[s, 7], h, 0.5 * W0, 3 * W0) / np.var(b[s, 4])
    assert frac_off > 5 * frac, (frac_off, frac)


def test_position_dropout_dead_reckons_smoothly_and_recovers_without_a_jump():
    drop = [(60.0, lambda s, d: s.set_fault("position", "dropout")),
            (70.0, lambda s, d: s.set_fault("position", "none"))]
    sim, dp, a = _run_with_dp("current", 100.0, events=drop)
    t, eta_hat, dr = a[:, 0], a[:, 7:9], a[:, 10]
    assert dr.max() == pytest.approx(10.0, abs=0.15)          # reported dead-reckoning time
    assert dr[-1] == 0.0
    step = np.linalg.norm(np.diff(eta_hat, axis=0), axis=1)
    before = step[(t[1:] > 40) & (t[1:] < 60)].max()
    during = step[(t[1:] > 60.1) & (t[1:] < 70)].max()
    after = step[(t[1:] >= 70) & (t[1:] < 85)].max()
    assert during < before                                     # no measurement noise: smooth drift
    assert after < 1.5 * before, (after, before)              # blended back in, no jump
    end = (t > 69.9) & (t < 70.0)
    err_end = np.linalg.norm(eta_hat[end] - a[end, 1:3], axis=1).max()
    assert err_end < 0.02                                       # 10 s of dead reckoning
    late = t > 85
    assert np.linalg.norm(eta_hat[late] - a[late, 1:3], axis=1).mean() < 0.006


def test_30_s_dropout_drift_stays_bounded_with_the_bias_held():
    # One realisation's error after 30 s is dominated by the velocity error at the dropout instant
    # (camera-noise-driven, ~1 mm/s -> ~3 cm in 30 s) and the double-integrated accelerometer noise
    # (120 µg -> σ ≈ 1.6 cm at 30 s), so the bound is on the mean over three seeds, plus a looser
    # bound per seed (decisions.md, Observer and control).
    errs = []
    for seed in (1, 2, 3):
        drop = [(60.0, lambda s, d: s.set_fault("position", "dropout"))]
        sim, dp, a = _run_with_dp("current", 90.0, seed=seed, events=drop)
        assert a[-1, 10] == pytest.approx(30.0, abs=0.15)   # first lost sample ≤ 0.1 s later
        assert "position reference lost" in " ".join(dp.alarms)
        errs.append(np.linalg.norm(a[-1, 7:9] - a[-1, 1:3]))
    assert np.mean(errs) < 0.05 and max(errs) < 0.08, errs


def test_switching_acceleration_and_yaw_rate_off_live():
    obs = Observer(V)
    m = _meas(0.0, (0.1, 0.2), 0.3, acc=(0.05, 0.0), r=0.01)
    for _k in range(50):
        obs.update(m, np.zeros(3), 0.04)
    x_on = obs.x.copy()
    obs.set_gains({"use_accel": False, "use_yaw_rate": False})
    assert obs.gains.use_accel is False
    for _k in range(50):
        e = obs.update(m, np.zeros(3), 0.04)
    assert np.all(np.isfinite(e.eta)) and not np.allclose(obs.x, x_on)
    with pytest.raises(ValueError, match="delta"):
        obs.set_gains({"delta": 0.5})
    with pytest.raises(ValueError):
        ObserverGains(wave_period=float("nan"))


def test_imu_dropout_keeps_the_estimate_running():
    drop = [(20.0, lambda s, d: s.set_fault("imu", "dropout")), (30.0, lambda s, d: s.set_fault("imu", "none"))]
    sim, dp, a = _run_with_dp("current", 40.0, events=drop)
    assert np.all(np.isfinite(a))
    assert np.linalg.norm(a[-1, 7:9] - a[-1, 1:3]) < 0.02


def test_gyro_assist_pulls_the_rate_beyond_the_dead_zone_by_the_exact_first_order_step():
    """The assist adds (1 − e^(−k h))·dz(ỹ₂) to r̂ after the linear update (docs/decisions.md, "Gyro assist"):
    two observers from the same state, with and without it, differ by exactly that."""
    h, k, dz = 0.04, 5.0, math.radians(2.0)
    out = []
    for assist in (0.0, k):
        obs = Observer(V, ObserverGains(rate_assist=assist))
        obs.update(_meas(0.0, (0.0, 0.0), 0.0), np.zeros(3), h)
        obs.x[32] = 0.5                          # r̂ 0.5 rad/s away from a gyro that reads 0
        obs.x[18:22] = 0.0                       # no wave-frequency yaw rate in the prediction
        obs.update(_meas(h, (0.0, 0.0), 0.0), np.zeros(3), h)
        out.append(float(obs.x[32]))
    assert out[1] - out[0] == pytest.approx(-(1.0 - math.exp(-k * h)) * (0.5 - dz), rel=1e-12)
    # inside the dead zone it does nothing
    same = []
    for assist in (0.0, k):
        obs = Observer(V, ObserverGains(rate_assist=assist))
        obs.update(_meas(0.0, (0.0, 0.0), 0.0), np.zeros(3), h)
        obs.x[32] = 0.5 * dz
        obs.x[18:22] = 0.0
        obs.update(_meas(h, (0.0, 0.0), 0.0), np.zeros(3), h)
        same.append(float(obs.x[32]))
    assert same[0] == same[1]


def test_a_returning_reference_slides_the_estimate_back_without_winding_up_the_bias():
    """At rest with exact measurements, a 0.3 m dead-reckoning offset is slid back over recovery_time
    along the raised cosine, outside the observer's dynamics: the innovation stays zero, so the bias
    does not move, and at the end the estimate sits on the reference (docs/theory/observer.md §7)."""
    obs, h = Observer(V), 0.04
    t = 0.0
    for _ in range(500):
        obs.update(_meas(t, (0.0, 0.0), 0.0), np.zeros(3), h)
        t += h
    for _ in range(25):                                   # 1 s without a position reference
        obs.update(_meas(t, (0.0, 0.0), 0.0, pos_ok=False), np.zeros(3), h)
        t += h
    obs.x[12] += 0.3                                      # the drift dead reckoning left behind
    b0 = obs.x[15:18].copy()
    north = []
    for _ in range(int(obs.gains.recovery_time / h) + 25):
        e = obs.update(_meas(t, (0.0, 0.0), 0.0), np.zeros(3), h)
        north.append(e.eta[0])
        t += h
    north = np.array(north)
    assert np.all(np.diff(north) <= 1e-9)                 # slides back monotonically, no overshoot
    assert abs(north[-1]) < 1e-3
    i0 = int(np.argmax(north < 0.3 - 1e-6)) - 1          # the gate first sees STREAK consistent samples
    assert 0 <= i0 <= 5
    k = int(obs.gains.recovery_time / h / 2)              # half way: s = 1/2 of the raised cosine
    assert north[i0 + k] == pytest.approx(0.15, abs=0.005)
    assert np.abs(obs.x[15:18] - b0).max() < 1e-3, (obs.x[15:18], b0)
