"""Inverse actuator map (App. D.4; docs/theory/allocation.md §4, round trip §8) and the scalar forward copy it
relies on."""
import math

import numpy as np
import pytest

from sim.config import load_vessel
from sim.dp.allocation.inverse import (
    ActuatorModel,
    bow_force,
    closed_form,
    inverse_bow,
    inverse_main,
    main_forces,
    tau_of,
)
from sim.plant.actuators import actuator_forces, unit_forces

V = load_vessel("cybership2")
M = ActuatorModel.of(V)
RNG = np.random.default_rng(11)


def test_scalar_forward_equals_sim_actuators():
    # The allocator reports cmd.tau with this copy; it must be sim.actuators' (E.5)-(E.8) exactly.
    for _ in range(300):
        w = RNG.uniform(-35, 35, 3) * np.array([1, 1, 2])
        d = RNG.uniform(-0.8, 0.8, 2)
        f = unit_forces(V, w, d)
        assert main_forces(M, w[0], d[0]) == pytest.approx(tuple(f[0]), rel=1e-14, abs=1e-16)
        assert bow_force(M, w[2]) == pytest.approx(f[2, 1], rel=1e-14)
        assert np.allclose(tau_of(M, w, d), actuator_forces(V, w, d), rtol=1e-13, atol=1e-15)


def test_spec_sample_point_closed_forms():
    # Closed-form accuracy: (20, 0.5) -> F = (1.1512, 0.6888) N -> c gives (20.014, 0.5016), a (19.985, 0.4981).
    fx, fy = main_forces(M, 20.0, 0.5)
    assert (fx, fy) == pytest.approx((1.1512, 0.6888), abs=1e-4)
    w, x = closed_form(M, fx, fy, "c")
    assert (w, x) == pytest.approx((20.014, 0.5016), abs=1e-3)
    w, x = closed_form(M, fx, fy, "a")
    assert (w, x) == pytest.approx((19.985, 0.4981), abs=1e-3)


def test_exact_inverse_round_trip():
    # Newton on the forward model recovers (ω, δ) to machine precision, both rudder signs.
    for _ in range(500):
        w, d = RNG.uniform(2.0, 30.0), RNG.uniform(-0.78, 0.78)
        fx, fy = main_forces(M, w, d)
        wi, di, sat = inverse_main(M, fx, fy)
        assert not sat
        assert wi == pytest.approx(w, rel=1e-10) and di == pytest.approx(d, rel=1e-9, abs=1e-12)
        assert math.copysign(1, di) == math.copysign(1, fy)


@pytest.mark.parametrize("variant", ["a", "b", "c"])
def test_t11_closed_form_round_trip_within_2_percent(variant):
    # Round trip: forward(inverse(F)) within 2 % of F for F_x in [0.01, 2] N and β inside the 32° sector.
    worst = 0.0
    for fx in np.linspace(0.01, 2.0, 25):
        for beta in np.radians(np.linspace(-32, 32, 17)):
            fy = fx * math.tan(beta)
            w, d, sat = inverse_main(M, fx, fy, variant)
            assert not sat
            gx, gy = main_forces(M, w, d)
            worst = max(worst, math.hypot(gx - fx, gy - fy) / math.hypot(fx, fy))
    assert worst < 0.02


def test_no_lateral_force_or_astern_gives_zero_rudder():
    # Step 1: δ = 0, ω from (E.5) ahead or astern; lateral force with F_x ≤ 0 cannot be met.
    assert inverse_main(M, 0.374, 0.0) == pytest.approx((10.0, 0.0, False))
    assert inverse_main(M, -0.505, 0.0) == pytest.approx((-10.0, 0.0, False))
    w, d, sat = inverse_main(M, -0.505, 0.1)
    assert (w, d, sat) == (pytest.approx(-10.0), 0.0, True)
    assert inverse_main(M, 0.2, 1e-13)[1] == 0.0          # rounding residue is not a rudder order


def test_direction_beyond_rudder_limit_keeps_surge():
    # Step 4: β = 45° needs δ > 45°: clamp at δ_max, keep F_x exactly, flag.
    w, d, sat = inverse_main(M, 0.1, 0.1)
    assert sat and d == pytest.approx(M.delta_max)
    fx, fy = main_forces(M, w, d)
    assert fx == pytest.approx(0.1, rel=1e-10) and 0 < fy < 0.1
    w, d, sat = inverse_main(M, 0.1, -0.1, "c")
    assert sat and d == pytest.approx(-M.delta_max)


def test_shaft_speed_limits_clip_and_flag():
    big = M.k_tp * (2 * M.omega_max[0]) ** 2
    w, d, sat = inverse_main(M, big, 0.0)
    assert sat and w == M.omega_max[0]
    w, sat = inverse_bow(M, -10.0)
    assert sat and w == -M.omega_max[2]
    w, sat = inverse_bow(M, 0.24)
    assert not sat and w == pytest.approx(36.116, abs=1e-3)   # static vectors, α_max = 0 row
