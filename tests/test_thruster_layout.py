"""Thruster layouts in the vessel files: Cybership II as one, the supply vessel's, and malformed ones refused
with the file and the field."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from server.routes.system import layout
from sim.config import VESSEL_DIR, ConfigError, Vessel, load_vessel, with_thruster
from sim.hydro.data import HydroData
from sim.plant.actuators import ActuatorDynamics, actuator_forces, power_coefficients
from sim.plant.unified import viscous_low_frequency

CS2 = load_vessel("cybership2")
SUPPLY = load_vessel("supply")


def test_cybership_layout_is_the_three_actuators_of_app_e():
    a = CS2.actuators
    assert [(t.name, t.type) for t in CS2.thrusters] == [("port", "propeller"), ("starboard", "propeller"),
                                                         ("bow", "tunnel")]
    assert (a.port_xy, a.starboard_xy, a.bow_x) == ((-0.54, -0.075), (-0.54, 0.075), 0.466)   # (E.9)-(E.11)
    assert (a.main.k_tp, a.main.k_tn, a.bow.k_tp, a.bow.k_tn) == (3.74e-3, 5.05e-3, 1.84e-4, 1.88e-4)  # Table E.2
    assert (a.rudder.k_ld1, a.rudder.delta_max_deg, a.rudder.rate_max_deg) == (0.927, 45.0, 60.0)
    # bow at 20 rev/s ahead: 1.84e-4 · 400 = 0.0736 N to starboard, its moment 0.466 · 0.0736 (7.5)
    assert actuator_forces(CS2, [0.0, 0.0, 20.0], [0.0, 0.0]) == pytest.approx([0.0, 0.0736, 0.466 * 0.0736])


def test_the_view_is_read_only_and_follows_an_edited_layout():
    with pytest.raises(Exception, match="frozen"):
        CS2.actuators.bow_x = 1.14
    moved = with_thruster(CS2, "bow", position=(1.14, 0.0))
    assert moved.actuators.bow_x == 1.14 and CS2.actuators.bow_x == 0.466
    wider = with_thruster(CS2, "port", rudder={"delta_max_deg": 30.0})
    assert wider.thrusters[0].rudder.delta_max_deg == 30.0 and wider.thrusters[0].rudder.k_ld1 == 0.927
    with pytest.raises(ConfigError, match="two propellers must be identical"):
        _ = wider.actuators                        # the 3-DOF allocators need both rudders alike
    with pytest.raises(ConfigError, match=r"thrusters\.bow.*omega_max.*0\.1"):
        with_thruster(CS2, "bow", omega_max=-1.0)
    with pytest.raises(ConfigError, match="no thruster named 'stern'.*port, starboard, bow"):
        with_thruster(CS2, "stern", omega_max=1.0)


def test_supply_vessel_layout_and_sizing():
    types = [t.type for t in SUPPLY.thrusters]
    assert types == ["propeller", "propeller", "tunnel", "tunnel", "azimuth"]
    units = {u.name: u for u in layout(SUPPLY).actuators}
    # K_T ρ d⁴ n²: 0.35 · 1025 · 3.4⁴ · 2.55² = 311.7 kN per main; P = 2π K_Q ρ d⁵ n³ = 2.18 MW
    assert units["port_main"].thrust_max == pytest.approx(0.35 * 1025 * 3.4 ** 4 * 2.55 ** 2, rel=1e-3)
    assert units["port_main"].power_max == pytest.approx(2.183e6, rel=1e-3)
    assert units["bow_1"].thrust_max == pytest.approx(105.0e3, rel=1e-3)      # 0.40 · 1025 · 2⁴ · 4²
    assert units["azimuth"].thrust_max == pytest.approx(118.1e3, rel=1e-3)    # 0.45 · 1025 · 2⁴ · 4²
    assert sum(u.power_max for u in units.values()) == pytest.approx(6.74e6, rel=1e-2)
    assert power_coefficients(CS2)[0] == pytest.approx(2 * math.pi * 0.03 * 1000 * 0.06 ** 5)
    with pytest.raises(ConfigError, match=r"Supply vessel: thrusters: .*2 propeller\(s\), 2 tunnel\(s\), 1 azimuth"):
        _ = SUPPLY.actuators


def test_supply_vessel_3dof_matrices_come_from_its_hydro_data():
    d = HydroData.load(VESSEL_DIR / SUPPLY.hydro)
    i = np.ix_([0, 1, 5], [0, 1, 5])
    A = d.A[0, 0][i]                            # the lowest frequency, 0.105 rad/s
    Bv = viscous_low_frequency(d)[i]            # B_v extrapolated to ω = 0, as the unified plant has it
    rb, am, dm = SUPPLY.rigid_body, SUPPLY.added_mass, SUPPLY.damping
    assert d.freqs[0] == pytest.approx(0.1047, abs=1e-4)
    assert (rb.mass, rb.iz, rb.mass * rb.xg) == pytest.approx((d.MRB[0, 0], d.MRB[5, 5], d.MRB[1, 5]), rel=1e-5)
    assert [-am.x_udot, -am.y_vdot, -am.y_rdot, -am.n_rdot] == pytest.approx([A[0, 0], A[1, 1], A[1, 2], A[2, 2]],
                                                                            rel=1e-5)
    assert [-dm.x_u, -dm.y_v, -dm.n_r] == pytest.approx([Bv[0, 0], Bv[1, 1], Bv[2, 2]], rel=1e-4)
    assert SUPPLY.hydrostatics.awp == pytest.approx(d.C[2, 2] / (1025 * 9.81), rel=1e-4)   # C33 = ρ g A_wp


BAD = [
    ('type = "tunnel"', 'type = "waterjet"', r"thrusters\.2: .*'waterjet'.*tags: 'tunnel', 'propeller', 'azimuth'"),
    ('name = "bow"', 'name = "port"', r"thrusters\.2\.name: 'port' is used twice"),
    ("position = [0.466, 0.0]", "position = [1.14, 0.0]", r"thrusters\.2\.position: \(1\.14, 0\) m is off the hull"),
    ("position = [0.466, 0.0]", "position = [0.466, nan]", r"thrusters\.2.*position"),
    ("direction_deg = 90.0", "direction_deg = 90.0\nslew_rate_deg = 5.0", r"thrusters\.2\.tunnel\.slew_rate_deg"),
    ("omega_max = 60.0", "omega_max = 0.0", r"thrusters\.2\.tunnel\.omega_max"),
]


@pytest.mark.parametrize("old,new,message", BAD)
def test_a_malformed_layout_is_refused_with_the_file_and_the_field(tmp_path: Path, old, new, message):
    text = (VESSEL_DIR / "cybership2.toml").read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as err:
        load_vessel(path)
    assert str(err.value).startswith(str(path))


def test_azimuth_forbidden_zones_and_the_hydro_file_are_checked(tmp_path: Path):
    text = (VESSEL_DIR / "supply.toml").read_text()
    (tmp_path / "supply-hydro.npz").write_bytes(b"")
    bad = tmp_path / "zones.toml"
    bad.write_text(text.replace("[[150.0, 210.0]]", "[[210.0, 150.0]]"))
    with pytest.raises(ConfigError, match=r"thrusters\.4\.forbidden_zones_deg\.0: \[210, 150\] deg is not a sector"):
        load_vessel(bad)
    missing = tmp_path / "nohydro.toml"
    missing.write_text(text.replace('hydro = "supply-hydro.npz"', 'hydro = "gone.npz"'))
    with pytest.raises(ConfigError, match="hydro: no file 'gone.npz' beside the vessel file"):
        load_vessel(missing)
    assert load_vessel(VESSEL_DIR / "supply.toml").hydro == "supply-hydro.npz"


def test_default_vessel_is_cybership_ii():
    assert Vessel().actuators.bow_x == 0.466 and len(Vessel().thrusters) == 3


def test_plant_steps_any_layout_to_hand_forces():
    """The supply vessel, ideal actuators (no lag, no slew limit): full ahead everywhere, the azimuth at 90°."""
    dyn = ActuatorDynamics(SUPPLY, dt=0.1, ideal=True)
    n = [t.omega_max for t in SUPPLY.thrusters]
    dyn.command(n, [0.0, 0.0], [math.pi / 2])
    X, Y, N = dyn.step()
    main = 47940.0 * 2.55 ** 2                     # k_Tp n² (E.5); δ = 0: no rudder drag
    tunnel, azimuth = 6560.0 * 16.0, 7380.0 * 16.0
    f = dyn.forces()
    assert f[0] == pytest.approx([main, 0.0]) and f[2] == pytest.approx([0.0, tunnel])
    assert f[4] == pytest.approx([0.0, azimuth], abs=1e-9 * azimuth)
    assert (X, Y) == pytest.approx((2 * main, 2 * tunnel + azimuth), rel=1e-12)
    # (7.5): the mains' moments cancel (y = ∓4.5 m); the bow units turn her to starboard
    assert N == pytest.approx(33.0 * tunnel + 29.5 * tunnel + 24.0 * azimuth, rel=1e-9)
    p = dyn.power()
    assert p[0] == pytest.approx(2 * math.pi * 0.045 * 1025 * 3.4 ** 5 * 2.55 ** 3, rel=1e-12)
    assert dyn.state.alpha == pytest.approx([math.pi / 2])


def test_azimuth_slews_at_its_rate_the_shorter_way_round():
    dyn = ActuatorDynamics(SUPPLY, dt=0.02)
    dyn.command([0.0] * 5, [0.0, 0.0], [math.radians(90.0)])
    for _ in range(50):
        dyn.step()
    assert math.degrees(dyn.state.alpha[0]) == pytest.approx(12.0)          # 12°/s for 1 s
    for _ in range(350):
        dyn.step()
    assert math.degrees(dyn.state.alpha[0]) == pytest.approx(90.0)          # there after 7.5 s, and stays
    dyn.command([0.0] * 5, [0.0, 0.0], [math.radians(-100.0)])              # 190° one way, 170° the other
    for _ in range(50):
        dyn.step()
    assert math.degrees(dyn.state.alpha[0]) == pytest.approx(102.0)         # through 180°, not back through 0°


def test_tunnel_direction_and_a_propeller_without_rudder():
    v = with_thruster(CS2, "bow", direction_deg=45.0)
    v = v.model_copy(update={"thrusters": [v.thrusters[0].model_copy(update={"rudder": None}), *v.thrusters[1:]]})
    dyn = ActuatorDynamics(v, dt=0.02, ideal=True)
    dyn.command([10.0, 0.0, 20.0], [0.3])          # one rudder left: the starboard one
    dyn.step()
    t = 1.84e-4 * 400.0
    f = dyn.forces()
    assert f[2] == pytest.approx([t / math.sqrt(2), t / math.sqrt(2)])
    assert f[0] == pytest.approx([3.74e-3 * 100.0, 0.0])                    # no lift without a rudder
    assert dyn.rudders == (1,) and dyn.state.delta == pytest.approx([0.3])
