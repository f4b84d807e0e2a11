"""Allocation for any layout (sim/dp/allocation/layout.py) on the supply vessel: power-model weights, τ met,
azimuths that slew toward the best direction and never into a forbidden zone, units out of the allocation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import load_vessel
from sim.dp.allocation import make_allocator
from sim.dp.allocation.layout import LayoutAllocator, allowed_cone
from sim.dp.allocation.params import load_params
from sim.plant.actuators import power_coefficients

SUPPLY = load_vessel("supply")


def allocator(**kw) -> LayoutAllocator:
    return LayoutAllocator(SUPPLY, load_params(alpha_max_deg=32.0, **kw))


def test_weights_are_power_per_newton_to_the_1_5():
    w = {u.name: u.weight for u in allocator().units}
    # c/k^1.5 with c = 2π K_Q ρ d⁵: main 2π·0.045·1025·3.4⁵ / 47940^1.5, azimuth 2π·0.06·1025·2⁵ / 7380^1.5
    main = 2 * math.pi * 0.045 * 1025 * 3.4 ** 5 / 47940.0 ** 1.5
    azimuth = 2 * math.pi * 0.060 * 1025 * 2.0 ** 5 / 7380.0 ** 1.5
    assert w["port_main"] == 1.0 and w["azimuth"] == pytest.approx(azimuth / main, rel=1e-12)   # 1.555
    assert w["bow_1"] == pytest.approx(1.855, abs=1e-3)


def test_pure_surge_splits_by_the_weights():
    a = allocator()
    cmd = a.allocate([100e3, 0.0, 0.0])
    # min Σ w f² with Σ f = X over the mains (w = 1) and the azimuth at α = 0 (w = 1.555): f ∝ 1/w
    share = 1.0 / (2.0 + 1.0 / a.units[4].weight)
    f = a.last_forces
    assert f[[0, 2]] == pytest.approx([100e3 * share] * 2, rel=1e-6)              # 37.8 kN per main
    assert f[6] == pytest.approx(100e3 * share / a.units[4].weight, rel=1e-6)     # 24.3 kN on the azimuth
    assert cmd.tau == pytest.approx([100e3, 0.0, 0.0], abs=1.0)
    assert cmd.omega[0] == pytest.approx(math.sqrt(100e3 * share / 47940.0), rel=1e-6)


def test_random_demands_within_capacity_are_met():
    a = allocator()
    rng = np.random.default_rng(17)
    for tau in rng.uniform(-1, 1, (40, 3)) * np.array([150e3, 100e3, 2.0e6]):
        cmd = a.allocate(tau)
        assert a.attainable
        assert a.B @ a.last_forces == pytest.approx(tau, abs=1e-3 * 150e3)
        # the inverse maps give the forces back: τ of the command within 1 % of the capacity
        assert cmd.tau == pytest.approx(tau, abs=0.01 * 150e3)
        assert np.all(np.abs(cmd.omega) <= [t.omega_max for t in SUPPLY.thrusters])


def slew(a: LayoutAllocator, tau, steps: int, dt: float = 0.1) -> list[float]:
    """Allocate repeatedly; the azimuth follows its command at its slew rate, as the plant's does."""
    alpha, seen = 0.0, []
    rate = math.radians(SUPPLY.thrusters[4].slew_rate_deg) * dt
    for _ in range(steps):
        a.set_feedback([alpha])
        cmd = a.allocate(tau)
        err = (cmd.alpha[0] - alpha + math.pi) % (2 * math.pi) - math.pi
        alpha += max(-rate, min(rate, err))
        seen.append(alpha)
    return seen


def test_the_azimuth_turns_toward_a_sway_demand_at_its_slew_rate():
    a = allocator()
    seen = slew(a, [0.0, 250e3, 0.0], 150)
    turn = np.degrees(np.diff([0.0, *seen]))
    assert turn.max() <= 1.2 + 1e-9 and turn.min() >= -1e-9      # 12°/s at 10 Hz, one way
    assert np.ptp(seen[-20:]) < math.radians(0.5)                 # it has arrived
    # where the relaxed problem (azimuth free) points it: it pushes to starboard, a little astern against
    # the rudders' forward thrust; and the force now lies along it
    assert 90.0 < math.degrees(seen[-1]) < 135.0
    assert math.atan2(a.last_forces[7], a.last_forces[6]) == pytest.approx(seen[-1], abs=math.radians(2.0))


def test_the_azimuth_never_points_into_its_forbidden_zone():
    a = allocator()
    seen = np.degrees(slew(a, [-200e3, 0.0, 0.0], 200))           # astern: it would want 180°
    assert not np.any((seen > 150.0 + 1e-6) & (seen < 210.0 - 1e-6))
    assert seen.max() == pytest.approx(150.0, abs=1.5) or seen.min() == pytest.approx(-150.0, abs=1.5)
    assert allowed_cone(math.radians(180.0), 0.2, a.units[4].zones) is None
    lo, hi = allowed_cone(math.radians(140.0), math.radians(20.0), a.units[4].zones)
    assert math.degrees(hi) <= 150.0 and math.degrees(lo) == pytest.approx(120.0)


def test_a_unit_out_of_the_allocation_gets_nothing():
    a = allocator()
    a.set_available([True, True, False, True, True])
    cmd = a.allocate([0.0, 80e3, 0.0])
    assert cmd.omega[2] == 0.0 and a.last_forces[4] == 0.0
    assert cmd.tau == pytest.approx([0.0, 80e3, 0.0], abs=0.01 * 150e3)
    with pytest.raises(ValueError, match="one flag per thruster"):
        a.set_available([True, False])


def test_cybership_qp_weights_follow_its_power_model():
    cs2 = load_vessel("cybership2")
    c = power_coefficients(cs2)
    qp = make_allocator("qp", cs2)
    # bow: c_bow/c_main (k_Tp,main/k_Tp,bow)^1.5 = 0.0260 · 91.6 = 2.39 per N^1.5, not 91.6
    assert qp.w[4] == pytest.approx(c[2] / c[0] * (3.74e-3 / 1.84e-4) ** 1.5, rel=1e-12)
    assert qp.w[4] == pytest.approx(2.39, abs=0.01)
