"""Wind feedforward (sim/dp/feedforward.py) and the squall experiment."""
import math

import numpy as np
import pytest

from sim.config import Wind
from sim.dp.feedforward import WindFeedforward
from sim.experiments.wind_feedforward import experiment
from sim.interfaces import Measurements
from sim.plant.environment.wind import wind_load


def meas(speed, direction, valid=True):
    return Measurements(t=0.0, position=np.zeros(2), position_valid=True, position_new=True, heading=0.0,
                        heading_valid=True, heading_new=True, accel=np.zeros(3), accel_comp=np.zeros(3),
                        gyro=np.zeros(3), imu_valid=True, wind_speed=speed, wind_direction=direction,
                        wind_valid=valid)


def test_steady_measured_wind_is_cancelled_exactly():
    cfg = Wind(speed=3.0, direction_deg=70.0)
    ff = WindFeedforward(cfg, length=1.255)
    for _ in range(200):
        ff.update(meas(3.0, math.radians(70.0)), 0.04)
    load = wind_load(cfg, 3.0, math.radians(70.0), 0.3, 0.02, -0.01, 1.255)
    assert ff.force(0.3, 0.02, -0.01) == pytest.approx(tuple(-x for x in load), rel=1e-9)
    # beam wind on the CS2 coefficients: ½ ρ c_y A_L V² = 0.5·1.226·0.8·0.10·9 = 0.441 N to cancel
    ff2 = WindFeedforward(cfg, 1.255)
    ff2.update(meas(3.0, math.pi / 2), 0.04)
    assert ff2.force(0.0, 0.0, 0.0)[1] == pytest.approx(-0.5 * 1.226 * 0.8 * 0.10 * 9.0, rel=1e-12)


def test_a_lost_anemometer_fades_the_feedforward_out():
    ff = WindFeedforward(Wind(), length=1.255, hold_time=10.0)
    ff.update(meas(3.0, 0.0), 0.04)
    f0 = ff.force(0.0, 0.0, 0.0)[0]
    for _ in range(250):                       # 10 s without the sensor: e^-1 of the speed, e^-2 of the force
        ff.update(meas(0.0, 0.0, valid=False), 0.04)
    assert ff.force(0.0, 0.0, 0.0)[0] == pytest.approx(f0 * math.exp(-2.0), rel=1e-6)


def test_squall_peak_deviation_ratio_below_07():
    r = experiment(seed=1, after=30.0)
    assert r["ratio"] < 0.7, r
    assert r["without"]["peak_after_m"] > 0.03
