"""Third-order reference model (docs/theory/controller.md §2; sim/dp/reference.py)."""
import math

import numpy as np
import pytest

from sim.dp.reference import ReferenceGains, ReferenceModel, rot

H = 0.04


def run(ref, seconds):
    P, V, A = [], [], []
    for _ in range(int(round(seconds / H))):
        ref.step(H)
        P.append(ref.pos.copy())
        V.append(ref.vel.copy())
        A.append(ref.acc.copy())
    return np.array(P), np.array(V), np.array(A)


@pytest.mark.parametrize("step", [0.3, 2.0, 20.0])
def test_steps_reach_the_setpoint_without_overshoot_within_the_limits(step):
    ref = ReferenceModel()
    ref.reset(np.zeros(3))
    psi = math.radians(min(10 * step, 120))
    ref.set_setpoint(step, -step, psi)
    P, V, A = run(ref, 400.0 + 10 * step)
    g = ref.gains
    assert np.all(np.abs(V) <= g.v_max + 1e-12) and np.all(np.abs(A) <= g.a_max + 1e-12)
    assert P[:, 0].max() <= step + 1e-6 and P[:, 1].min() >= -step - 1e-6 and P[:, 2].max() <= psi + 1e-6
    assert np.allclose(P[-1], [step, -step, psi], atol=1e-6)


def test_small_step_follows_the_linear_third_order_model():
    """0.3 m with ω_r = 0.3: no limit is touched and the response is 1 − e^{−ωt}(1 + ωt + ω²t²/2)."""
    ref = ReferenceModel()
    ref.reset(np.zeros(3))
    ref.set_setpoint(0.0, 0.3, 0.0)
    P, V, A = run(ref, 20.0)
    w, t = 0.3, 20.0
    exact = 0.3 * (1 - math.exp(-w * t) * (1 + w * t + (w * t) ** 2 / 2))
    assert P[-1, 1] == pytest.approx(exact, rel=0.02)
    assert np.abs(V[:, 1]).max() < ref.gains.v_max_y


def test_heading_goes_the_short_way_round():
    ref = ReferenceModel()
    ref.reset(np.array([0.0, 0.0, math.radians(170)]))
    ref.set_setpoint(0.0, 0.0, math.radians(-170))
    P, V, _ = run(ref, 120.0)
    assert V[:, 2].min() >= -1e-8                        # turns to port → starboard, +20°, not −340°
    eta_d, _, _ = ref.outputs()
    assert eta_d[2] == pytest.approx(math.radians(-170), abs=1e-4)
    assert P[-1, 2] == pytest.approx(math.radians(190), abs=1e-4)


def test_centre_of_rotation_outputs_satisfy_5_8_to_5_10():
    """η̇_d = R(ψ_d)ν_d and d/dt ν_d = ν̇_d for a heading change about a crane tip 1 m ahead."""
    ref = ReferenceModel(ReferenceGains(cor_x=1.0))
    ref.reset(np.zeros(3))
    psi = math.radians(30)
    tip = np.array([1.0, 0.0])
    origin = tip - rot(psi)[:2, :2] @ tip          # vessel-origin setpoint that keeps the tip in place
    ref.set_setpoint(origin[0], origin[1], psi)
    prev = None
    for k in range(1500):
        ref.step(H)
        eta, nu, nud = ref.outputs()
        if prev is not None and k > 100:
            eta_dot = (eta - prev[0]) / H
            assert np.allclose(eta_dot, rot(0.5 * (eta[2] + prev[0][2])) @ (0.5 * (nu + prev[1])), atol=2e-4)
            assert np.allclose((nu - prev[1]) / H, 0.5 * (nud + prev[2]), atol=2e-4)
        prev = (eta, nu, nud)
    # the COR (crane tip) did not move: the hull swung about it
    eta, _, _ = ref.outputs()
    assert eta[2] == pytest.approx(psi, abs=1e-5)
    assert np.allclose(eta[:2] + rot(eta[2])[:2, :2] @ tip, tip, atol=1e-9)
    assert np.allclose(ref.pos[:2], tip, atol=1e-12)


def test_bypass_is_a_raw_step_and_bad_input_is_refused():
    ref = ReferenceModel(ReferenceGains(enabled=False))
    ref.reset(np.zeros(3))
    ref.set_setpoint(0.0, 0.3, 0.0)
    ref.step(H)
    assert ref.outputs()[0][1] == pytest.approx(0.3)
    with pytest.raises(ValueError, match="finite"):
        ref.set_setpoint(float("nan"), 0.0, 0.0)
    with pytest.raises(ValueError, match="omega_x"):
        ref.set_gains({"omega_x": 50.0})
