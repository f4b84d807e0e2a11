"""Configuration that fails softly: a bad scenario or vessel file is skipped with one clear line (file,
field, allowed range), listed as invalid with its reason in /api/scenarios, and the others are served.
A vessel is validated in full when the catalogue loads, never at session create."""
from __future__ import annotations

import os
import shutil

import httpx
import pytest

from server.testing import ServerProcess
from sim.config import CONFIG_DIR, ConfigError, catalog, check_vessel, load_scenario, load_vessel, use_config_dir


def bad_config(root):
    """config/ with the real files and a handful of broken ones."""
    (root / "vessels").mkdir()
    (root / "scenarios").mkdir()
    shutil.copy(CONFIG_DIR / "vessels" / "cybership2.toml", root / "vessels")
    for name in ("calm", "training"):
        shutil.copy(CONFIG_DIR / "scenarios" / f"{name}.toml", root / "scenarios")
    (root / "vessels" / "negative.toml").write_text("[rigid_body]\nmass = -5.0\n")
    (root / "vessels" / "binary.toml").write_bytes(bytes(range(256)))
    (root / "scenarios" / "windy.toml").write_text('name = "windy"\n[environment.wind]\nspeed = 99.0\n')
    (root / "scenarios" / "garbled.toml").write_text("[environment\nspeed = ")
    (root / "scenarios" / "binary.toml").write_bytes(b"\xff\xfe\x00\x01" * 64)
    (root / "scenarios" / "heavy.toml").write_text('name = "heavy"\nvessel = "negative"\n')
    return root


@pytest.fixture
def restore_config_dir():
    yield
    use_config_dir(CONFIG_DIR)
    os.environ.pop("DP_CONFIG_DIR", None)


def test_the_catalogue_skips_bad_files_with_their_reason(tmp_path, restore_config_dir):
    use_config_dir(bad_config(tmp_path))
    cat = catalog()
    assert sorted(cat.scenarios) == ["calm", "training"] and sorted(cat.vessels) == ["cybership2"]
    why = {(b["kind"], b["name"]): b["error"] for b in cat.invalid}
    assert set(why) == {("vessel", "negative"), ("vessel", "binary"), ("scenario", "windy"),
                        ("scenario", "garbled"), ("scenario", "binary"), ("scenario", "heavy")}
    assert "rigid_body.mass" in why["vessel", "negative"] and "allowed range [0.001, 1e+09] kg" in why["vessel",
                                                                                                      "negative"]
    assert "environment.wind.speed" in why["scenario", "windy"] and "[0, 30] m/s" in why["scenario", "windy"]
    assert "binary.toml: not UTF-8" in why["vessel", "binary"] and "binary.toml: not UTF-8" in why["scenario",
                                                                                                  "binary"]
    assert "malformed TOML" in why["scenario", "garbled"]
    assert "vessel: 'negative' is invalid" in why["scenario", "heavy"]
    assert all("\n" not in e for e in why.values())


def test_binary_file_names_the_file(tmp_path):
    p = tmp_path / "x.toml"
    p.write_bytes(b"\x80\x81\x82")
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert str(p) in str(e.value) and "UTF-8" in str(e.value)


def test_mass_matrix_must_be_positive_definite():
    v = load_vessel("cybership2")
    check_vessel(v)                                   # M = diag(25.8, 33.8, 2.76): fine
    # Sway-yaw block with Y_ṙ = N_v̇ = −10 kg m: m23 = 0 − (−10) = 10, det = 33.8 · 2.76 − 10² = −6.712 < 0.
    bad = v.model_copy(update={"added_mass": v.added_mass.model_copy(update={"y_rdot": -10.0, "n_vdot": -10.0})})
    with pytest.raises(ConfigError) as e:
        check_vessel(bad, "bad.toml")
    assert "positive definite" in str(e.value) and "-6.712" in str(e.value)


def test_server_starts_with_bad_files_and_lists_them(tmp_path):
    root = bad_config(tmp_path)
    with ServerProcess(["--workers", "1", "--no-viser", "--scenario", "calm", "--config-dir", str(root)]) as srv:
        listed = httpx.get(srv.url + "/api/scenarios").json()
        r = httpx.post(srv.url + "/api/sessions", json={"scenario": "heavy"})
        ok = httpx.post(srv.url + "/api/sessions", json={"scenario": "training"})
        log = srv.log()
    valid = {s["name"] for s in listed if s["valid"]}
    invalid = {(s["kind"], s["name"]): s for s in listed if not s["valid"]}
    assert valid == {"calm", "training"} and len(invalid) == 6
    assert invalid["scenario", "windy"]["file"].endswith("windy.toml")
    assert r.status_code == 422 and "invalid" in r.json()["detail"] and "rigid_body.mass" in r.json()["detail"]
    assert ok.status_code == 201
    assert "Traceback" not in log
    skipped = [ln for ln in log.splitlines() if "skipped invalid" in ln]
    assert len(skipped) == 6 and all("toml" in ln for ln in skipped)
