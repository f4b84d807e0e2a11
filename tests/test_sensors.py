"""Sensor rates, noise and fault hooks match the configuration."""
import math

import numpy as np
import pytest

from sim.simulation import Simulation


def collect(sim, seconds):
    pos, psi, acc, truth = [], [], [], []
    for _ in range(int(round(seconds / sim.dt))):
        sim.step()
        p, h, i = sim.sensors.position, sim.sensors.heading, sim.sensors.imu
        if p.new:
            pos.append(p.value.copy())
            truth.append(sim.eta[:2] + sim.eta_wf[:2])
            p.new = False
        if h.new:
            psi.append(h.value)
            h.new = False
        if i.new:
            acc.append(i.accel_comp.copy())
            i.new = False
    return np.array(pos), np.array(psi), np.array(acc), np.array(truth)


def test_rates_and_noise_match_configuration():
    sim = Simulation.from_scenario("calm", seed=5)
    pos, psi, acc, truth = collect(sim, 100.0)
    cfg = sim.scenario.sensors
    assert len(pos) == pytest.approx(100.0 * cfg.position.rate, abs=1)
    assert len(psi) == pytest.approx(100.0 * cfg.heading.rate, abs=1)
    assert len(acc) == pytest.approx(100.0 * cfg.imu.rate, abs=1)
    assert (pos - truth).std(axis=0) == pytest.approx([cfg.position.noise] * 2, rel=0.1)
    assert np.std(psi) == pytest.approx(math.radians(cfg.heading.noise_deg), rel=0.1)
    assert acc[:, :2].std(axis=0) == pytest.approx([cfg.imu.accel_noise] * 2, rel=0.1)
    # At rest and level, the compensated acceleration has zero mean and the raw one reads -g.
    assert abs(acc[:, 0].mean()) < 4 * cfg.imu.accel_noise / math.sqrt(len(acc))
    assert sim.sensors.imu.accel[2] == pytest.approx(-sim.vessel.g, abs=0.01)


def test_accelerometer_measures_body_acceleration_and_bias():
    imu = {"accel_noise": 0.0, "accel_bias": [0.01, 0.0, 0.0]}
    sim = Simulation.from_scenario("calm", seed=1, sensors={"imu": imu})
    sim.set_tau([1.0, 0.0, 0.0])
    sim.run(0.5)
    # u̇ = (τ − d11 u)/m11, plus the configured bias.
    expected = (1.0 - 2.0 * sim.nu[0]) / 25.8 + 0.01
    assert sim.sensors.imu.accel_comp[0] == pytest.approx(expected, rel=1e-3)


def test_dropout_freeze_and_jump():
    sim = Simulation.from_scenario("calm", seed=2)
    sim.run(1.0)
    sim.set_fault("position", "dropout")
    sim.run(1.0)
    m = sim.sensors.measurements(sim.t)
    assert not m.position_valid and not m.position_new
    sim.set_fault("position", "freeze")
    sim.run(0.5)
    frozen = sim.sensors.position.value.copy()
    sim.run(1.0)
    assert sim.sensors.position.valid and np.array_equal(sim.sensors.position.value, frozen)
    sim.set_fault("position", "jump", 2.0)
    sim.run(0.5)
    assert sim.sensors.position.value[0] == pytest.approx(2.0, abs=0.05)
    sim.set_fault("heading", "drift", 1.0)     # 1 deg/s
    sim.run(10.0)
    assert math.degrees(sim.sensors.heading.value) == pytest.approx(10.0, abs=0.2)
    with pytest.raises(ValueError, match="fault mode"):
        sim.set_fault("imu", "melted")
    sim.set_fault("bow", "trip")
    sim.set_actuators([0.0, 0.0, 30.0], [0.0, 0.0])
    sim.run(1.0)
    assert sim.actuators.state.omega[2] == 0.0
