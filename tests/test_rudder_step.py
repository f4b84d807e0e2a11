"""Shortened Ch. 7 experiment (sim.experiments.rudder_step): the peak happens at the step, so 8 s
of closed loop show the peak ratios; the full 60 s run is `make experiments`."""
import json

import numpy as np
import pytest

from sim.experiments import rudder_step as rs  # noqa: E402


@pytest.fixture(scope="module")
def short():
    return rs.experiment([0.0, 32.0], seed=1, duration=8.0)


def test_peak_ratios_and_rudder_signs(short):
    runs, result = short
    r = result["ratios_to_alpha0"]["32"]
    assert 0.11 <= r["peak_main"] <= 0.19 and r["peak_main"] == pytest.approx(0.153, abs=0.01)
    assert 0.40 <= r["peak_bow"] <= 0.60 and r["peak_bow"] == pytest.approx(0.496, abs=0.01)
    checks = {c["check"]: c["pass"] for c in result["acceptance"]}
    assert checks["tracking differs by < 5 mm"] and checks["port rudder ≤ 0, starboard ≥ 0 throughout"]
    # The step demand τ_y ≈ 0.24 N right after t = 2 s (docs/theory/allocation.md §7) and the α = 0 run has no
    # rudder at all.
    base, r32 = runs
    k = np.searchsorted(base.t, 2.0) + 2
    assert base.tau_cmd[k, 1] == pytest.approx(0.24, abs=0.02)
    assert np.all(base.delta == 0.0) and r32.delta[:, 1].max() > np.radians(30)


def test_static_equivalence_of_the_peak(short):
    # At the peak the ratio is a static property of allocation + inverse map (docs/theory/allocation.md §7): the α = 0
    # peak starboard shaft speed is the 3×3 solution for the τ_c the loop produced at that instant.
    runs, _ = short
    base = runs[0]
    k = int(np.argmax(np.abs(base.omega[:, 1])))
    from sim.config import load_vessel
    from sim.dp.allocation import make_allocator
    cmd = make_allocator("pinv", load_vessel("cybership2")).allocate(base.tau_cmd[k])
    assert cmd.omega == pytest.approx(base.omega[k], rel=1e-9)   # ideal actuators: ω = ω_cmd


def test_cli_writes_json_and_plot(tmp_path):
    out, png = tmp_path / "out.json", tmp_path / "out.png"
    rs.main(["--alpha-max", "0", "32", "--duration", "4", "--json", str(out), "--plot", str(png)])
    data = json.loads(out.read_text())
    assert [r["alpha_max_deg"] for r in data["runs"]] == [0.0, 32.0]
    run32 = data["runs"][1]
    assert set(run32["peak_power"]) >= {"port", "starboard", "bow"}
    assert set(run32["energy"]) >= {"port", "starboard", "bow", "total"}
    assert run32["energy"]["total"] == pytest.approx(sum(run32["energy"][n] for n in ("port", "starboard", "bow")))
    assert "final_position_error" in run32 and data["setup"]["actuators"].startswith("ideal")
    assert png.stat().st_size > 10_000
