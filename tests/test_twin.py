"""Twin simulation (sim/twin.py; the A/B twin criteria of docs/experiments.md): lock-step, identical environments,
the energy ratio shown against the one computed from the energy logs, Froude scaling, command fan-out, export."""
import math

import numpy as np
import pytest

from sim.dp.modes import DPSystem  # noqa: E402
from sim.experiments.twin import log_csv, log_table
from sim.simulation import Simulation  # noqa: E402
from sim.twin import LOG_COLS, EnergyLog, TwinSimulation, froude_factors, parse_twin

PINV = {"allocation": "pinv"}
RUDDER32 = {"allocation": "rudder", "alpha_max_deg": 32.0}


def until_dp(twin: TwinSimulation) -> None:
    """Step until the observer has a fix and Auto position is accepted by both runs."""
    for _ in range(500):
        ok, _ = twin.dp.request_mode("auto_position")
        if ok:
            return
        twin.step()
    raise AssertionError("Auto position never accepted")


@pytest.fixture(scope="module")
def sway_step():
    """The sway step on the 'training' sea (waves Hs 1 cm, current, gusty wind): A pinv, B rudder 32°.
    Both runs' environments are compared at every step on the way."""
    twin = TwinSimulation("training", seed=3, a=PINV, b=RUDDER32)
    env_diff = []
    until_dp(twin)
    t_step = twin.t + 1.0
    while twin.t < t_step:
        twin.step()
    twin.dp.set_setpoint(0.0, 0.30, 0.0)
    elev = []
    for _k in range(int(round(10.0 / twin.dt))):
        twin.step()
        a, b = twin.a, twin.b
        assert a.t == b.t and a.step_count == b.step_count
        env_diff.append(max(abs(a.waves.elevation - b.waves.elevation),
                            float(np.max(np.abs(np.asarray(a.current.velocity_n) - np.asarray(b.current.velocity_n)))),
                            abs(a.wind.speed - b.wind.speed), abs(a.wind.direction - b.wind.direction)))
        elev.append(a.waves.elevation)
    return twin, env_diff, np.array(elev)


def test_both_runs_see_the_same_sea_at_the_same_time(sway_step):
    twin, env_diff, elev = sway_step
    assert max(env_diff) == 0.0                   # bit-identical waves, current and wind
    assert np.std(elev) > 1e-3                    # a real sea: Hs 1 cm gives σ ≈ Hs/4 = 2.5 mm
    snap = twin.snapshot()
    assert snap["environment"] == snap["b"]["environment"]
    assert snap["t"] == snap["b"]["t"] and snap["twin"]["lockstep"]
    # ... and the two vessels really are different runs (the rudders make B's command differ)
    assert snap["actuators"]["starboard"]["omega"] != snap["b"]["actuators"]["starboard"]["omega"]


def test_ratio_shown_equals_ratio_from_the_energy_logs(sway_step):
    twin, _, _ = sway_step
    shown = twin.snapshot()["twin"]["ratio"]
    log = twin.log.array()
    col = {n: log[:, i] for i, n in enumerate(LOG_COLS)}
    # Energy from the logged shaft power of every physics step (trapezoid), independently of the
    # simulations' own running integral.
    e = {r: {n: float(np.trapezoid(col[f"{r}_power_{n}"], col["t"])) for n in ("port", "starboard", "bow")}
         for r in ("a", "b")}
    for n in ("port", "starboard", "bow"):
        assert shown[n] == pytest.approx(e["b"][n] / e["a"][n], rel=1e-12)
    tot = {r: sum(e[r].values()) for r in e}
    assert shown["total"] == pytest.approx(tot["b"] / tot["a"], rel=1e-12)
    mains = {r: e[r]["port"] + e[r]["starboard"] for r in e}
    assert shown["mains"] == pytest.approx(mains["b"] / mains["a"], rel=1e-12)
    # the logged running integrals end where the snapshot's energies are
    snap = twin.snapshot()
    assert col["a_energy_bow"][-1] == snap["energy"]["bow"] and col["b_energy_port"][-1] == snap["b"]["energy"]["port"]
    # the point of the exercise: the rudders save most of the mains' energy in the step
    assert shown["mains"] < 0.5 and shown["total"] < 0.7


def test_tracking_is_the_same_in_both_runs(sway_step):
    twin, _, _ = sway_step
    err = twin.snapshot()["twin"]["error"]
    # same force demand in both (exact allocation): the vessels move alike; 10 s into the step
    assert twin.a.x[1] == pytest.approx(twin.b.x[1], abs=5e-3)
    assert 0.05 < twin.a.x[1] < 0.30
    assert err["a"]["position"] == pytest.approx(math.hypot(twin.a.x[0] - 0.0, twin.a.x[1] - 0.30), abs=1e-12)


def test_froude_factors_and_full_scale_energy(sway_step):
    f = froude_factors(70.0)
    assert f["energy"] == 24_010_000.0                      # 70^4
    assert f["power"] == pytest.approx(2_869_743.891, rel=1e-9)   # 70^3.5
    assert f["time"] == pytest.approx(8.366600265, rel=1e-9)      # √70
    assert f["power"] * f["time"] == pytest.approx(f["energy"], rel=1e-12)
    twin, _, _ = sway_step
    s = twin.snapshot()
    tw = s["twin"]
    assert tw["energy_wh"]["a"]["total"] == pytest.approx(s["energy"]["total"] / 3600.0, rel=1e-15)
    assert tw["energy_wh_full"]["b"]["bow"] == pytest.approx(tw["energy_wh"]["b"]["bow"] * 70 ** 4, rel=1e-12)
    assert tw["froude"]["t_full"] == pytest.approx(s["t"] * math.sqrt(70), rel=1e-12)


def test_same_allocation_twice_gives_identical_runs_and_ratio_one():
    twin = TwinSimulation("training", seed=5, a=RUDDER32, b=RUDDER32)
    until_dp(twin)
    twin.dp.set_setpoint(0.1, 0.2, 0.1)
    twin.run(3.0)
    s = twin.snapshot()
    b = s.pop("b")
    s.pop("twin")
    assert s == b
    assert all(v == 1.0 for v in twin.ratios().values())


def test_run_a_equals_a_single_session_with_the_same_commands():
    # The twin adds nothing to run A: a standalone Simulation + DPSystem (pinv) given the same commands at
    # the same steps is bit-identical (the common capacity is pinv's, the smaller one).
    twin = TwinSimulation("training", seed=2, a=PINV, b=RUDDER32)
    sim = Simulation.from_scenario("training", 2)
    dp = DPSystem(sim.vessel, sim.scenario)
    dp.set_allocator("pinv", None)
    sim.gnc = dp
    for k in range(400):
        if k == 60:
            assert twin.dp.request_mode("auto_position")[0] and dp.request_mode("auto_position")[0]
        if k == 100:
            twin.dp.set_setpoint(0.0, 0.2, 0.0)
            dp.set_setpoint(0.0, 0.2, 0.0)
        if k == 250:
            twin.set_environment({"current": {"speed": 0.05}})
            sim.set_environment({"current": {"speed": 0.05}})
        twin.step()
        sim.step()
    a = twin.snapshot()
    a.pop("b"), a.pop("twin")
    assert a == sim.snapshot()


def test_commands_go_to_both_and_allocation_is_fixed():
    twin = TwinSimulation("calm", seed=1, a=PINV, b={"allocation": "rudder", "alpha_max_deg": 20})
    ok, reason = twin.dp.request_mode("auto_position")         # no fix yet at t = 0: both refuse
    assert not ok and "observer" in reason
    assert twin.dp.a.mode == twin.dp.b.mode == "standby"
    twin.set_environment({"waves": {"hs": 0.02, "tp": 1.0}})
    assert twin.a.environment == twin.b.environment and twin.b.environment.waves.hs == 0.02
    twin.set_fault("bow", "trip")
    assert twin.a.actuators.tripped[2] and twin.b.actuators.tripped[2]
    twin.dp.set_joystick(0.5, -0.25, 0.1)
    assert list(twin.dp.a.joystick) == list(twin.dp.b.joystick) == [0.5, -0.25, 0.1]
    np.testing.assert_array_equal(twin.dp.a.capacity, twin.dp.b.capacity)   # same force per joystick unit
    with pytest.raises(ValueError, match="allocation"):
        twin.dp.set_allocator("qp", 10.0)
    with pytest.raises(ValueError, match="allocation"):
        twin.dp.set_gains("allocation", {"r0_x": 0.0})
    out = twin.dp.set_gains("controller", {"preset": "ch7"})
    assert twin.dp.b.controller.gains.model_dump() == out
    runs = twin.run_config()
    assert runs["b"] == {"allocation": "rudder", "alpha_max_deg": 20.0, "label": "rudder-assisted α_max 20°"}


def test_twin_spec_errors_name_the_field():
    with pytest.raises(ValueError, match=r"a\.alpha_max_deg.*allowed range \[0, 45\] deg"):
        parse_twin({"a": {"allocation": "rudder", "alpha_max_deg": 50}, "b": PINV})
    with pytest.raises(ValueError, match=r"b\.allocation"):
        parse_twin({"a": PINV, "b": {"allocation": "thrusters"}})
    with pytest.raises(ValueError, match=r"a\.alpha_max_deg.*finite"):
        parse_twin({"a": {"allocation": "rudder", "alpha_max_deg": float("nan")}, "b": PINV})
    with pytest.raises(ValueError, match="b: Field required"):
        parse_twin({"a": PINV})


def test_energy_log_thins_but_keeps_exact_energies():
    log = EnergyLog(max_rows=8)
    for k in range(40):
        log.append([k * 0.02] + [float(k)] * (len(LOG_COLS) - 1))
    assert log.stride == 8 and log.n <= 8
    t = log.column("t")
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), 8 * 0.02)             # rows every 8 steps after thinning twice
    assert log.column("a_energy_bow")[-1] == round(t[-1] / 0.02)   # the row's own value, not interpolated


def test_csv_export_columns_and_ratio(sway_step):
    twin, _, _ = sway_step
    data = twin.log.array(every=5)
    text = log_csv(data, twin.froude)
    lines = text.strip().split("\n")
    head = lines[0].split(",")
    assert head[:2] == ["t_s", "t_full_s"] and head[-1] == "ratio_energy_total_b_over_a"
    assert "a_energy_total_Wh_fullscale" in head and "b_power_bow_W" in head
    assert len(lines) == 1 + len(data)
    last = dict(zip(head, lines[-1].split(",")))
    assert float(last["ratio_energy_total_b_over_a"]) == twin.ratios()["total"]
    assert float(last["t_s"]) == twin.t
    first = dict(zip(head, lines[1].split(",")))
    assert first["ratio_energy_total_b_over_a"] == ""           # no energy yet at t = 0: no ratio
    names, table = log_table(data, twin.froude)
    i = names.index("b_energy_total_Wh_fullscale")
    assert table[-1, i] == pytest.approx(twin.snapshot()["twin"]["energy_wh_full"]["b"]["total"], rel=1e-12)


def test_twin_on_the_thesis_scenario_gives_the_ch7_experiments_energy_ratios():
    # Scenario events (DP on, the 0.30 m step at t = 2 s) drive both runs; A = pinv is the thesis' α_max = 0
    # baseline. The shaft power is c·|ω|³ with one c for both mains, so the ratios of the twin's energies (J)
    # are the experiment's ratios of ∫(|ω|/ω_max)³ dt (sim.experiments.rudder_step, same loop).
    from sim.experiments import rudder_step as rs
    twin = TwinSimulation("thesis-ch7-sway-step", seed=1, a=PINV, b=RUDDER32)
    twin.run(8.0)
    _, result = rs.experiment([0.0, 32.0], seed=1, duration=8.0)
    ref = result["ratios_to_alpha0"]["32"]
    got = twin.ratios()
    assert got["mains"] == pytest.approx(ref["energy_main"], rel=1e-12)
    assert got["bow"] == pytest.approx(ref["energy_bow"], rel=1e-12)
    assert twin.dp.mode == "auto_position" and twin.snapshot()["twin"]["error"]["b"]["position"] < 0.3


def test_energy_breakdown_follows_the_layout():
    from sim.twin import energy_breakdown
    e = energy_breakdown([1.0, 2.0, 4.0, 8.0, 16.0], ("pm", "sm", "b1", "b2", "az"), ("pm", "sm"))
    assert e == {"pm": 1.0, "sm": 2.0, "b1": 4.0, "b2": 8.0, "az": 16.0, "mains": 3.0, "total": 31.0}
    with pytest.raises(ValueError):
        energy_breakdown([1.0, 2.0], ("pm", "sm", "b1"))           # one energy per thruster


def test_sway_step_on_the_supply_vessel_saves_energy_with_its_rudders():
    """The A/B sway step Froude-scaled to the 82.8 m vessel (0.3 k = 19.8 m), shortened to 60 s after the step
    (the full one: docs/experiments.md, `python -m sim.experiments.twin --scenario supply-calm`)."""
    twin = TwinSimulation("supply-calm", seed=1, a=PINV, b=RUDDER32)
    assert twin.thrusters == ("port_main", "stbd_main", "bow_1", "bow_2", "azimuth")
    assert twin.mains == ("port_main", "stbd_main") and twin.froude["energy"] == 1.0
    until_dp(twin)
    twin.dp.set_setpoint(0.0, 19.8, 0.0)
    twin.run(60.0)
    snap = twin.snapshot()["twin"]
    e = twin.energies()
    for r in ("a", "b"):
        assert e[r]["total"] == pytest.approx(sum(e[r][n] for n in twin.thrusters), rel=1e-12)
        assert snap["energy_wh"][r]["total"] == pytest.approx(e[r]["total"] / 3600.0, rel=1e-12)
    assert twin.ratios()["total"] < 0.6 and twin.ratios()["mains"] < 0.6          # 0.14 and 0.15 after 487 s
    assert abs(twin.a.x[1] - twin.b.x[1]) < 1.0                                   # the same manoeuvre
    head = log_csv(twin.log.array(50), twin.froude, thrusters=twin.thrusters).split("\n")[0].split(",")
    assert "b_power_azimuth_W" in head and "a_energy_bow_2_J" in head


def test_a_vessel_without_rudders_is_refused_with_its_name():
    from sim.config import load_vessel, with_thruster
    from sim.twin import require_rudders
    v = load_vessel("supply")
    require_rudders(v)
    bare = with_thruster(with_thruster(v, "port_main", rudder=None), "stbd_main", rudder=None)
    with pytest.raises(ValueError, match="twin: vessel .* has no rudder"):
        require_rudders(bare)
