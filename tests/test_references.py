"""Redundant sensors (sim/dp/references.py): pooling, median test, freeze and variance tests, gyro voting,
and a DGNSS jump with three references in closed loop (docs/theory/sensors.md §6)."""
import math

import numpy as np
import pytest

from sim.config import ConfigError, SensorSettings, load_scenario, validate
from sim.config import Scenario as ScenarioModel
from sim.dp import references as R
from sim.dp.modes import DPSystem
from sim.interfaces import Measurements, Sample
from sim.names import POSITION_REFS
from sim.simulation import Simulation


def meas(t=0.0, positions=(), gyros=(), winds=()) -> Measurements:
    return Measurements(t=t, position=np.zeros(2), position_valid=True, position_new=True, heading=0.0,
                        heading_valid=True, heading_new=True, accel=np.zeros(3), accel_comp=np.zeros(3),
                        gyro=np.zeros(3), imu_valid=True, position_refs=tuple(positions), gyros=tuple(gyros),
                        winds=tuple(winds))


def refs(n_pos=3, n_head=3, n_wind=2, noise=0.01, noise_deg=0.2):
    s = load_scenario("redundant").sensors.model_dump()
    for c in [s["position"], *s["position_extra"]]:
        c["noise"] = noise
    for c in [s["heading"], *s["heading_extra"]]:
        c["noise_deg"] = noise_deg
    s["position_extra"], s["heading_extra"] = s["position_extra"][:n_pos - 1], s["heading_extra"][:n_head - 1]
    s["wind_extra"] = s["wind_extra"][:n_wind - 1]
    return R.References(validate(SensorSettings, s, "sensors"))


def test_inverse_variance_weights_of_variances_1_and_4_are_0_8_and_0_2():
    # w_i = σ_i⁻² / Σ σ_j⁻²: 1/(1 + 1/4) = 0.8, (1/4)/(5/4) = 0.2
    assert R.inverse_variance_weights([1.0, 4.0]) == pytest.approx([0.8, 0.2], abs=1e-15)
    assert R.inverse_variance_weights([2.0, 2.0, 2.0]) == pytest.approx([1 / 3] * 3, abs=1e-15)


def test_pooled_position_of_two_references_is_the_inverse_variance_mean():
    r = refs(n_pos=2, noise=0.01)
    r.position.sigma = [1.0, 2.0]               # variances 1 and 4
    m = r.pool(meas(positions=[Sample("position", (1.0, 0.0), True, True), Sample("position2", (2.0, 5.0), True, True)],
                    gyros=[Sample("heading", (0.0,), True, True)], winds=[Sample("wind", (1.0, 0.0), True, True)]))
    assert r.position.weight == pytest.approx([0.8, 0.2])
    # 0.8·1 + 0.2·2 = 1.2 N; 0.8·0 + 0.2·5 = 1.0 E
    assert m.position.tolist() == pytest.approx([1.2, 1.0])


def test_median_of_three():
    assert R.median([3.0, 1.0, 2.0]) == 2.0
    assert R.median([4.0, 1.0, 2.0, 3.0]) == 2.5
    # across ±180°: 179°, −179° and 178° have the median 179°
    a = R.angular_median([math.radians(d) for d in (179.0, -179.0, 178.0)], math.radians(179.0))
    assert math.degrees(a) == pytest.approx(179.0)


def test_median_test_rejects_the_reference_far_from_the_median_of_three():
    r = refs()
    samples = [Sample("position", (0.00, 0.00), True, True), Sample("position2", (0.30, 0.0), True, True),
               Sample("position3", (0.01, -0.01), True, True)]
    m = r.pool(meas(positions=samples, gyros=[Sample(n, (0.0,), True, True) for n in ("heading", "heading2",
                                                                                      "heading3")]))
    assert r.position.status == ["ok", "rejected", "ok"]
    assert r.position.weight[1] == 0.0
    # the median is (0.01, 0.00) component-wise, 0.29 m from (0.30, 0.00)
    assert "0.29 m from the median of 3" in r.position.detail[1]
    # the two left have σ = 0.01 m both: pooled at equal weight
    assert m.position.tolist() == pytest.approx([0.005, -0.005])


def test_freeze_detection_after_n_identical_samples():
    f = R.FreezeTest(n=5)
    for k in range(4):                         # 4 identical samples: not yet
        assert not f.update((1.0, 2.0)), k
    assert f.update((1.0, 2.0))                # the 5th
    assert not f.update((1.0, 2.001))          # it moves again: no longer frozen


def test_variance_test_rejects_a_noisy_reference_but_not_a_jump():
    rng = np.random.default_rng(3)
    r = refs(n_pos=2, n_head=1, n_wind=1)
    status = []
    for k in range(60):
        noisy = (k >= 30) * 5.0                # σ × 6 from sample 30
        x1 = tuple(rng.normal(0.0, 0.01, 2))
        x2 = tuple(rng.normal(0.0, 0.01 * (1.0 + noisy), 2))
        jump = 0.2 if 10 <= k < 30 else 0.0   # reference 1 jumps by 0.2 m for 20 samples
        r.pool(meas(t=0.1 * k, positions=[Sample("position", (x1[0] + jump, x1[1]), True, True),
                                          Sample("position2", x2, True, True)],
                    gyros=[Sample("heading", (0.0,), True, True)], winds=[Sample("wind", (1.0, 0.0), True, True)]))
        status.append(tuple(r.position.status))
    assert all(s[0] != "noisy" for s in status)           # a jump is two large differences, capped
    assert status[-1][1] == "noisy"
    assert r.position.weight == [1.0, 0.0]


def test_gyro_voting_with_one_frozen_gyro():
    """The vessel turns at 1°/s; gyro 3 freezes at t = 1 s. The freeze test names it after FREEZE_SAMPLES
    samples, and the vote is the mean of the two good ones (equal nominal σ: weights 1/2; their samples here
    without noise, so the variance estimates stay below the nominal one)."""
    r = refs(n_pos=1, n_head=3, n_wind=1)
    frozen = None
    for k in range(40):                        # 10 Hz
        t = 0.1 * k
        psi = math.radians(1.0) * t
        g = [psi + math.radians(0.1), psi - math.radians(0.05)]     # two good gyros, 0.15° apart
        if k == 10:
            frozen = psi
        g3 = psi if frozen is None else frozen
        m = r.pool(meas(t=t, positions=[Sample("position", (0.0, 0.0), True, True)],
                        gyros=[Sample("heading", (g[0],), True, True), Sample("heading2", (g[1],), True, True),
                               Sample("heading3", (g3,), True, True)], winds=[Sample("wind", (1.0, 0.0), True, True)]))
        if k == 10 + R.FREEZE_SAMPLES - 2:
            assert r.heading.status[2] != "frozen"      # N − 1 identical samples: not yet
        if k == 10 + R.FREEZE_SAMPLES - 1:
            assert r.heading.status[2] == "frozen"      # the N-th
    assert r.heading.weight[2] == 0.0
    assert r.heading.weight[:2] == pytest.approx([0.5, 0.5])
    assert m.heading == pytest.approx(0.5 * (g[0] + g[1]), abs=1e-12)
    assert "Gyro 3 (heading3) frozen: identical samples (freeze test)" in r.alarms


def test_two_references_that_disagree_the_one_farther_from_the_prediction_goes():
    r = refs(n_pos=2, n_head=1, n_wind=1)
    r.pool(meas(positions=[Sample("position", (0.0, 0.0), True, True), Sample("position2", (0.5, 0.0), True, True)],
                gyros=[Sample("heading", (0.0,), True, True)], winds=[Sample("wind", (1.0, 0.0), True, True)]),
           predicted_ne=(0.45, 0.0))
    assert r.position.status == ["rejected", "ok"]


def test_deselected_reference_is_left_out_and_back_when_selected():
    r = refs()
    samples = [Sample(n, (0.0, 0.0), True, True) for n in ("position", "position2", "position3")]
    gy = [Sample("heading", (0.0,), True, True)]
    r.select("position2", False)
    r.pool(meas(positions=samples, gyros=gy))
    assert r.position.status[1] == "deselected" and r.position.weight[1] == 0.0
    r.select("position2", True)
    r.pool(meas(positions=samples, gyros=gy))
    assert r.position.status[1] == "ok" and r.position.weight[1] > 0.0
    with pytest.raises(ValueError, match="not fitted"):
        refs(n_pos=1).select("position3", False)


def test_one_of_each_passes_the_measurements_unchanged():
    r = R.References(load_scenario("thesis-ch7-sway-step").sensors)
    m = meas()
    assert r.pool(m) is m
    sim = Simulation.from_scenario("thesis-ch7-sway-step", seed=1)
    assert not sim.sensors.redundant and sim.sensors.measurements(0.0).position_refs == ()


def test_extra_sensors_leave_the_first_ones_draws_unchanged():
    """The redundant sensors draw from streams appended at the end: the first reference's samples are the same
    with and without them."""
    scen = load_scenario("redundant")
    bare = validate(ScenarioModel, {**scen.model_dump(), "sensors": {**scen.sensors.model_dump(), "position_extra": [],
                                                                      "heading_extra": [], "wind_extra": []}}, "t")
    a, b = Simulation(scen, seed=4), Simulation(bare, seed=4)
    for _ in range(200):
        a.step()
        b.step()
        assert a.sensors.position.value.tolist() == b.sensors.position.value.tolist()
        assert a.sensors.heading.value == b.sensors.heading.value
    assert a.sensors.positions[1].value.tolist() != a.sensors.position.value.tolist()


def test_at_most_three_position_references():
    data = load_scenario("redundant").model_dump()
    data["sensors"]["position_extra"] *= 2
    with pytest.raises(ConfigError, match="position_extra"):
        validate(ScenarioModel, data, "scenario")


def _run(sim, dp, seconds, log, t_fault):
    for _ in range(int(round(seconds / sim.dt))):
        sim.step()
        for a in dp.alarms:
            if a not in [x for _, x in log]:
                log.append((sim.t - t_fault, a))


def test_dgnss_jump_rejected_by_the_median_within_2_s_and_the_vessel_holds():
    sim = Simulation.from_scenario("redundant", seed=1)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    sim.run(30.0)
    assert dp.mode == "auto_position" and dp.alarms == []
    t0 = sim.t
    sim.set_fault("position2", "jump", 0.3)            # DGNSS 2 jumps 0.3 m (21 m full scale) north
    log, worst, rejected_at = [], 0.0, None
    for _ in range(int(30.0 / sim.dt)):
        _run(sim, dp, sim.dt, log, t0)
        if rejected_at is None and dp.references.position.status[1] == "rejected":
            rejected_at = sim.t - t0
        worst = max(worst, math.hypot(sim.x[0], sim.x[1]))
    assert rejected_at is not None and rejected_at < 2.0
    assert dp.references.position.weight[1] == 0.0
    assert worst < 0.3                                   # inside the console's default alarm circle
    # the alarms, in order: the rejection (after ALARM_DELAY), and nothing else (no lost position, no gate)
    texts = [a for _, a in log]
    assert texts == ["DGNSS 2 (position2) rejected: median test"], texts
    assert log[0][0] < 2.0
    assert "from the median of 3" in dp.snapshot()["references"]["position"][1]["detail"]
    sim.set_fault("position2", "none")
    sim.run(2.0)
    assert dp.references.position.status == ["ok", "ok", "ok"] and dp.alarms == []


def test_wind_feedforward_uses_the_pooled_anemometers():
    sim = Simulation.from_scenario("redundant", seed=2)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    dp.select_sensor("wind", False)
    sim.run(2.0)          # wind sensors at 2 Hz: a new sample at t = 2 s, after the last control update ...
    sim.step()            # ... which the next one takes
    w2 = sim.sensors.winds[1]
    assert dp.references.wind.weight == [0.0, 1.0]
    assert (dp.meas.wind_speed, dp.meas.wind_direction) == w2.value
    assert dp.snapshot()["references"]["wind"][0]["status"] == "deselected"


def test_one_of_each_deselected_is_lost_and_shown():
    r = R.References(load_scenario("calm").sensors)
    m = meas()
    assert r.pool(m) is m and r.snapshot()["position"][0]["weight"] == 1.0
    r.select("position", False)
    out = r.pool(m)
    assert not out.position_valid and not out.position_new and out.heading_valid
    assert r.snapshot()["position"][0]["status"] == "deselected"


def test_the_dgnss_jump_exercise_as_shipped_is_caught_by_the_median_test():
    """The exercise file's own timeline (config/exercises/dgnss-jump.toml): its jump at 25 s is rejected
    within 2 s, and the vessel stays inside the exercise's alarm radius."""
    from sim.exercise import load_exercise
    ex = load_exercise("dgnss-jump")
    sim = Simulation.from_scenario(ex.scenario, seed=ex.seed)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    ex.schedule_into(sim)
    t_fault = ex.first_fault_t()
    fault = next(i for i in ex.timeline if i.kind == "fault")
    k = POSITION_REFS.index(fault.target)
    log, worst, rejected_at = [], 0.0, None
    for _ in range(int(round((t_fault + 15.0) / sim.dt))):
        _run(sim, dp, sim.dt, log, t_fault)
        if sim.t > t_fault:
            worst = max(worst, math.hypot(sim.x[0], sim.x[1]))
            if rejected_at is None and dp.references.position.status[k] == "rejected":
                rejected_at = sim.t - t_fault
    assert dp.mode == "auto_position"
    assert rejected_at is not None and rejected_at < 2.0, rejected_at
    assert worst < ex.objectives.alarm_radius_m
    assert [a for t, a in log if t > 0] == [f"DGNSS 2 ({fault.target}) rejected: median test"]
