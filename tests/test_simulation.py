"""The loop: contract, determinism, attitude, configuration errors."""
import json
import math

import pytest

from sim.config import ConfigError, load_scenario, load_vessel, scenario_names
from sim.plant.attitude import restoring
from sim.simulation import Simulation


def test_contract_snapshot_is_json():
    sim = Simulation.from_scenario("current", seed=1)
    sim.run(20.0)
    snap = sim.snapshot()
    assert snap["t"] == pytest.approx(20.0)
    assert len(snap["eta"]) == 3 and len(snap["nu"]) == 3
    json.loads(json.dumps(snap, allow_nan=False))
    assert set(snap["actuators"]) == {"port", "starboard", "bow"}


def run_json(scenario, seed, seconds=30.0):
    sim = Simulation.from_scenario(scenario, seed=seed)
    sim.set_actuators([8.0, 6.0, -10.0], [0.2, 0.1])
    out = []
    for _ in range(int(seconds / 5)):
        sim.run(5.0)
        out.append(json.dumps(sim.snapshot()))
    return out


def test_same_seed_bit_identical_other_seed_differs():
    a, b = run_json("training", 7), run_json("training", 7)
    assert a == b
    assert run_json("training", 8) != a


def test_every_scenario_loads_and_runs():
    for name in scenario_names():
        Simulation.from_scenario(name, seed=0).run(1.0)
    assert {"calm", "current", "thesis-ch6", "thesis-ch7-sway-step"} <= set(scenario_names())
    assert load_scenario("thesis-ch6").environment.waves.hs == 0.02


def test_attitude_heel_from_thrust_and_roll_period():
    v = load_vessel("cybership2")
    sim = Simulation.from_scenario("calm", seed=0)
    sim.set_tau([0.0, 1.0, 0.0])
    sim.run(30.0)
    _, k_roll, _ = restoring(v)
    # (2.59): τ4 = −z_bt τ2, static heel φ = τ4 / (ρ g V0 GM_T).
    assert sim.attitude.roll == pytest.approx(-v.hydrostatics.z_thrust * sim.tau_thr[1] / k_roll, rel=1e-3)
    period = 2 * math.pi * math.sqrt(v.hydrostatics.ix / k_roll)
    assert 1.2 < period < 1.4   # ≈1.3 s at model scale (docs/theory/vessel-and-environment.md §4)


def test_bad_files_name_file_field_and_range(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[environment.current]\nspeed = 9.0\n')
    with pytest.raises(ConfigError) as err:
        load_scenario(bad)
    msg = str(err.value)
    assert "bad.toml" in msg and "environment.current.speed" in msg and "[0, 5]" in msg
    broken = tmp_path / "broken.toml"
    broken.write_text("[simulation\n")
    with pytest.raises(ConfigError, match="broken.toml: malformed TOML"):
        load_scenario(broken)
    typo = tmp_path / "typo.toml"
    typo.write_text('[simulation]\ndtt = 0.01\n')
    with pytest.raises(ConfigError, match="simulation.dtt"):
        load_scenario(typo)
    nan = tmp_path / "nan.toml"
    nan.write_text('[environment.wind]\nspeed = nan\n')
    with pytest.raises(ConfigError, match="environment.wind.speed"):
        load_scenario(nan)
    step = tmp_path / "step.toml"
    step.write_text('[simulation]\ndt = 0.02\ncontrol_period = 0.03\n')
    with pytest.raises(ConfigError, match="control_period: must be a whole multiple"):
        load_scenario(step)
