"""Shortened Chapter 6 replay (sim/experiments/accel_feedback.py); the full run is `make experiments`."""
import json
import math

import pytest

from sim.experiments import accel_feedback as af


def test_table_6_2_check_matches_the_state_feedback_analysis():
    t = af.table_62()
    assert t["low"]["ratio_w0.1"] == pytest.approx(1 / 1.78, abs=0.005)
    assert t["high"]["ratio_w0.1"] == pytest.approx(1 / 3.0, abs=0.005)
    assert t["high"]["hinf_x"] == pytest.approx(0.333, abs=0.02) and t["low"]["h2_x"] == pytest.approx(0.548, abs=0.02)


def test_shortened_replay_writes_the_documented_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / "af.json", tmp_path / "af.png"
    assert af.main(["--duration", "150", "--seeds", "1", "--analyse-from", "50",
                    "--json", str(out), "--plot", str(png)]) == 0
    res = json.loads(out.read_text())
    assert [r["preset"] for r in res["runs"]] == ["pid", "low", "high"]
    for r in res["runs"]:
        assert r["seed"] == 1
        for k in ("s_x", "s_y", "x_rms", "s_tau1", "tau1_rms", "tau1_mean"):
            assert math.isfinite(r[k])
        assert 0 < r["s_x"] < 0.05 and r["tau1_rms"] >= abs(r["tau1_mean"])
    assert png.stat().st_size > 10_000
    text = capsys.readouterr().out
    assert "Table 6.3" in text and "Table 6.2" in text and "Drift-rejection criterion" in text
    # same wave seed for all three presets: the drift force each run saw is identical
    drift = {r["preset"]: r["drift_mean"] for r in res["runs"]}
    assert drift["pid"] == pytest.approx(drift["high"], rel=1e-12)
