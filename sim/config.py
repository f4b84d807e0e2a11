"""Typed configuration: vessel and scenario models loaded from TOML under config/.

Every numeric field carries its allowed range; a bad file fails at load with
ConfigError naming the file, the field and that range.
"""
from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import annotated_types
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError

from sim.names import AllocationMethod, Mode, SensorFaultMode

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
# Vessels and scenarios may come from another directory (DP_CONFIG_DIR, `python -m server --config-dir`);
# read from the environment so the server's spawned worker processes see the same files.
_SCENARIO_ROOT = Path(os.environ.get("DP_CONFIG_DIR") or CONFIG_DIR)
VESSEL_DIR = _SCENARIO_ROOT / "vessels"
SCENARIO_DIR = _SCENARIO_ROOT / "scenarios"


def use_config_dir(path: str | Path) -> None:
    """Take vessels/ and scenarios/ from `path` from now on, in this process and the ones it starts."""
    global VESSEL_DIR, SCENARIO_DIR, _catalog
    os.environ["DP_CONFIG_DIR"] = str(Path(path).resolve())
    VESSEL_DIR, SCENARIO_DIR = Path(path) / "vessels", Path(path) / "scenarios"
    _catalog = None


class ConfigError(ValueError):
    """A configuration file or object is malformed or out of range."""


class NotForVessel(ConfigError):
    """Valid on its own, outside what this vessel allows (its scale, its wave data): the server answers 409."""


class Strict(BaseModel):
    # Unknown keys are typos; non-finite numbers never enter the simulation.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=False)


Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


def F(default: Any, lo: float | None = None, hi: float | None = None, unit: str = "", desc: str = "") -> Any:
    """A field with a range, a unit and a description (used by the API and the gain pages)."""
    extra = {"unit": unit} if unit else {}
    return Field(default, ge=lo, le=hi, description=desc, json_schema_extra=extra or None)


# --------------------------------------------------------------------------- vessel

class Hull(Strict):
    length: float = F(1.255, 0.1, 500, "m", "length over all L_OA (Table E.1)")
    beam: float = F(0.29, 0.01, 100, "m", "beam [A]")
    draft: float = F(0.11, 0.005, 30, "m", "draft [A]")


class RigidBody(Strict):
    mass: float = F(23.8, 1e-3, 1e9, "kg", "m (Table E.1)")
    iz: float = F(1.76, 1e-6, 1e12, "kg m^2", "I_z (Table E.1)")
    xg: float = F(0.0, -100, 100, "m", "x_G (Table E.1)")


class AddedMass(Strict):
    x_udot: float = F(-2.0, -1e9, 0, "kg", "X_u̇ (Table E.1)")
    y_vdot: float = F(-10.0, -1e9, 0, "kg", "Y_v̇ (Table E.1)")
    y_rdot: float = F(0.0, -1e10, 1e10, "kg m", "Y_ṙ (Table E.1)")
    n_vdot: float = F(0.0, -1e10, 1e10, "kg m", "N_v̇ (Table E.1)")
    n_rdot: float = F(-1.0, -1e12, 0, "kg m^2", "N_ṙ (Table E.1)")


class Damping(Strict):
    x_u: float = F(-2.0, -1e9, 0, "kg/s", "X_u (Table E.1)")
    y_v: float = F(-7.0, -1e9, 0, "kg/s", "Y_v (Table E.1)")
    y_r: float = F(-0.1, -1e10, 1e10, "kg m/s", "Y_r (Table E.1)")
    n_v: float = F(-0.1, -1e10, 1e10, "kg m/s", "N_v (Table E.1)")
    n_r: float = F(-0.5, -1e12, 0, "kg m^2/s", "N_r (Table E.1)")
    # Quadratic terms [A]: the thesis names D_N(ν_r) (2.28) but gives no values.
    x_uu: float = F(0.0, -1e9, 0, "kg/m", "X_|u|u [A]")
    y_vv: float = F(0.0, -1e9, 0, "kg/m", "Y_|v|v [A]")
    n_rr: float = F(0.0, -1e12, 0, "kg m^2", "N_|r|r [A]")


class Hydrostatics(Strict):
    """Decoupled heave/roll/pitch for the 3D view only (docs/theory/vessel-and-environment.md §4) [A]."""
    awp: float = F(0.29, 1e-4, 1e5, "m^2", "waterplane area A_wp ≈ 0.8 L B")
    gm_t: float = F(0.03, 1e-4, 100, "m", "transverse metacentric height GM_T")
    gm_l: float = F(1.4, 1e-3, 1e4, "m", "longitudinal metacentric height GM_L")
    ix: float = F(0.29, 1e-6, 1e12, "kg m^2", "roll inertia incl. added mass")
    iy: float = F(3.5, 1e-6, 1e12, "kg m^2", "pitch inertia incl. added mass")
    a33: float = F(23.8, 0, 1e9, "kg", "heave added mass (A33 ≈ m)")
    zeta: float = F(0.1, 0.0, 2.0, "-", "damping ratio of the heave/roll/pitch modes")
    z_thrust: float = F(0.08, -10, 100, "m", "thruster depth z_bt below the origin (2.59-2.60)")
    wave_roll_gain: float = F(0.4, 0, 10, "rad/(rad)", "roll response per unit wave slope [A]")
    wave_pitch_gain: float = F(0.4, 0, 10, "rad/(rad)", "pitch response per unit wave slope [A]")


class Propeller(Strict):
    k_tp: float = F(3.74e-3, 1e-9, 1e9, "N s^2", "k_Tp, ω ≥ 0 (E.5, Table E.2)")
    k_tn: float = F(5.05e-3, 1e-9, 1e9, "N s^2", "k_Tn, ω < 0 (E.5, Table E.2)")
    omega_max: float = F(30.0, 0.1, 1e4, "rev/s", "shaft-speed limit [A]")
    time_constant: float = F(0.1, 0.0, 100, "s", "first-order shaft-speed lag [A]; 0 = ideal")
    diameter: float = F(0.06, 1e-3, 20, "m", "propeller diameter d (D.55)")
    k_q: float = F(0.03, 0.0, 1.0, "-", "torque coefficient K_Q at zero advance [A]; P = 2π K_Q ρ d⁵ |n|³")


class Rudder(Strict):
    k_lw: float = F(2.10e-2, 0, 10, "s", "k_Lω (Table E.3)")
    k_ld1: float = F(0.927, 0, 10, "1/rad", "k_Lδ1 (Table E.3)")
    k_ld2: float = F(-0.557, -10, 10, "1/rad^2", "k_Lδ2 (Table E.3)")
    k_dw: float = F(9.64e-3, 0, 10, "s", "k_Dω (Table E.3)")
    k_dd1: float = F(0.079, 0, 10, "1/rad", "k_Dδ1 (Table E.3)")
    k_dd2: float = F(0.615, 0, 10, "1/rad^2", "k_Dδ2 (Table E.3)")
    delta_max_deg: float = F(45.0, 0.0, 60.0, "deg", "rudder-angle limit δ_max [A]")
    rate_max_deg: float = F(0.0, 0.0, 1000.0, "deg/s", "rudder rate limit [A]; 0 = none")


# ---- thruster layout: one [[thrusters]] table per unit (docs/theory/allocation.md §10)

class ThrusterBase(Propeller):
    """What every thruster has: a name, a position in b, the thrust and power model (E.5) and a lag.
    Frozen: a layout changes by replacing `Vessel.thrusters`, so views built from it stay true."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    name: str = Field(..., min_length=1, max_length=32, pattern=r"^[a-z][a-z0-9_]*$",
                      description="unique name, lower case (used in commands, faults and the console)")
    position: Vec2 = Field(..., description="(x, y) of the thrust's point of action in b [m], x forward, "
                                            "y to starboard")


class TunnelThruster(ThrusterBase):
    type: Literal["tunnel"]
    direction_deg: float = F(90.0, -180.0, 180.0, "deg", "direction of positive thrust in b (90: to starboard)")


class MainPropeller(ThrusterBase):
    type: Literal["propeller"]
    rudder: Rudder | None = None          # a rudder in the propeller's slipstream (E.6)-(E.7)


class AzimuthThruster(ThrusterBase):
    type: Literal["azimuth"]
    slew_rate_deg: float = F(12.0, 0.1, 360.0, "deg/s", "azimuth slew-rate limit [A]")
    forbidden_zones_deg: list[tuple[float, float]] = Field(
        default_factory=list, max_length=8,
        description="thrust-direction sectors [from, to] in deg, counted clockwise from ahead, that the unit "
                    "must not point into (its jet would hit the hull or another thruster)")
    retractable: bool = False


ThrusterSpec = Annotated[TunnelThruster | MainPropeller | AzimuthThruster, Field(discriminator="type")]


def _cybership_layout() -> list:
    """Cybership II's three actuators (App. E): two stern propellers with Becker rudders, r_t1 and r_t2
    (E.9)-(E.10), and the bow tunnel at x = 0.466 m (not the printed 1.14 m of (E.11), docs/decisions.md)."""
    main, rudder = Propeller(), Rudder()
    bow = Propeller(k_tp=1.84e-4, k_tn=1.88e-4, omega_max=60.0, time_constant=0.1, diameter=0.03, k_q=0.025)
    return [MainPropeller(type="propeller", name="port", position=(-0.54, -0.075), rudder=rudder, **main.model_dump()),
            MainPropeller(type="propeller", name="starboard", position=(-0.54, 0.075), rudder=rudder,
                          **main.model_dump()),
            TunnelThruster(type="tunnel", name="bow", position=(0.466, 0.0), **bow.model_dump())]


class Actuators(BaseModel):
    """Cybership II's layout as the 3-DOF plant and its allocators read it: two identical propellers with
    identical rudders (port, starboard) and one tunnel thrusting to starboard. A read-only view of
    `Vessel.thrusters` (see `Vessel.actuators`)."""
    model_config = ConfigDict(frozen=True)
    main: Propeller
    bow: Propeller
    rudder: Rudder
    port_xy: Vec2
    starboard_xy: Vec2
    bow_x: float


def _propeller_part(t: ThrusterBase) -> Propeller:
    return Propeller(**{k: getattr(t, k) for k in Propeller.model_fields})


def cybership_actuators(thrusters: list, source: str = "vessel") -> Actuators:
    """The three-actuator view of a layout, or a ConfigError saying why the layout is not of that kind."""
    props = sorted((t for t in thrusters if t.type == "propeller"), key=lambda t: t.position[1])
    tunnels = [t for t in thrusters if t.type == "tunnel"]
    shape = (f"{len(props)} propeller(s), {len(tunnels)} tunnel(s), "
             f"{sum(t.type == 'azimuth' for t in thrusters)} azimuth(s)")
    if len(thrusters) != 3 or len(props) != 2 or len(tunnels) != 1:
        raise ConfigError(f"{source}: thrusters: the 3-DOF plant and its allocators handle Cybership II's layout "
                          f"(two propellers with rudders and one tunnel); this one has {shape}")
    port, stbd = props
    bow = tunnels[0]
    if port.rudder is None or stbd.rudder is None or port.rudder != stbd.rudder \
            or _propeller_part(port) != _propeller_part(stbd):
        raise ConfigError(f"{source}: thrusters: the two propellers must be identical, each with the same rudder")
    if not (port.position[1] < 0.0 < stbd.position[1]):
        raise ConfigError(f"{source}: thrusters: one propeller to port (y < 0) and one to starboard (y > 0)")
    if bow.position[1] != 0.0 or bow.direction_deg != 90.0:
        raise ConfigError(f"{source}: thrusters.{bow.name}: the tunnel must sit on the centre line (y = 0) and "
                          "thrust to starboard (direction_deg = 90)")
    return Actuators(main=_propeller_part(port), bow=_propeller_part(bow), rudder=port.rudder,
                     port_xy=tuple(port.position), starboard_xy=tuple(stbd.position), bow_x=bow.position[0])


class Sensors(Strict):
    """Sensor mounting that belongs to the vessel (rates and noise live in the scenario)."""
    imu_xyz: Vec3 = (0.0, 0.0, 0.0)   # lever arm p_bI of the IMU in b [m] (3.11)


class Vessel(Strict):
    name: str = "Cybership II"
    scale: float = F(70.0, 1.0, 1000.0, "-", "Froude scale factor λ of the model")
    rho: float = F(1000.0, 900, 1100, "kg/m^3", "water density (fresh water in the basin)")
    g: float = F(9.81, 9.7, 9.9, "m/s^2", "gravity")
    hydro: str | None = Field(None, pattern=r"^[A-Za-z0-9_.-]+\.npz$",
                              description="hydrodynamic data beside the vessel file (config/vessels/*.npz) for "
                                          "the 6-DOF unified model of Fossen (2005); none: the 3-DOF model only")
    hull: Hull = Hull()
    rigid_body: RigidBody = RigidBody()
    added_mass: AddedMass = AddedMass()
    damping: Damping = Damping()
    hydrostatics: Hydrostatics = Hydrostatics()
    thrusters: list[ThrusterSpec] = Field(default_factory=_cybership_layout, min_length=1, max_length=16)
    sensors: Sensors = Sensors()

    _view: tuple = PrivateAttr(default=(None, None))

    @property
    def actuators(self) -> Actuators:
        """Cybership II's three-actuator view of `thrusters` (ConfigError for any other layout), built once
        per layout: the units are frozen, so only an assignment to `thrusters` changes it."""
        layout, view = self._view
        if layout is not self.thrusters:
            view = cybership_actuators(self.thrusters, self.name)
            self._view = (self.thrusters, view)
        return view


# --------------------------------------------------------------------------- scenario

class SimulationSettings(Strict):
    dt: float = F(0.02, 1e-4, 0.1, "s", "fixed physics step (RK4)")
    control_period: float = F(0.04, 1e-4, 1.0, "s", "observer/controller/allocation period, a multiple of dt")
    duration: float = F(60.0, 0.0, 1e6, "s", "default length of a headless run")
    coriolis: bool = True        # C(ν) of (2.67); the thesis' CS2 model (E.2.2) leaves it out
    nonlinear_damping: bool = False  # D_N(ν_r) of (2.28)
    ideal_actuators: bool = False    # no shaft lag, no rudder rate limit


class Current(Strict):
    speed: float = F(0.0, 0.0, 5.0, "m/s", "mean current speed V_c")
    direction_deg: float = F(0.0, -360, 360, "deg", "direction the current flows toward, from North (β_c)")
    variation_speed: float = F(0.0, 0.0, 2.0, "m/s", "std of the slowly varying part (1st-order Markov)")
    variation_direction_deg: float = F(0.0, 0.0, 90.0, "deg", "std of the slowly varying direction")
    variation_time: float = F(120.0, 1.0, 1e5, "s", "time constant of the slow variation")
    model: Literal["linear", "thesis"] = "linear"  # D_L ν_r, or current through D_N only (2.72)


class Wind(Strict):
    speed: float = F(0.0, 0.0, 30.0, "m/s", "mean wind speed V_w")
    direction_deg: float = F(0.0, -360, 360, "deg", "direction the wind blows toward ψ_w")
    gust_std: float = F(0.0, 0.0, 10.0, "m/s", "gust std (1st-order Markov on the speed)")
    gust_time: float = F(5.0, 0.1, 1000, "s", "gust time constant")
    rho_air: float = F(1.226, 1.0, 1.5, "kg/m^3", "air density")
    area_frontal: float = F(0.03, 0.0, 1e4, "m^2", "A_T [A]")
    area_lateral: float = F(0.10, 0.0, 1e5, "m^2", "A_L [A]")
    cx: float = F(0.6, 0.0, 3.0, "-", "C_u peak [A]: C_u(γ) = cx cos γ")
    cy: float = F(0.8, 0.0, 3.0, "-", "C_v peak [A]: C_v(γ) = cy sin γ")
    cn: float = F(0.1, 0.0, 1.0, "-", "C_r peak [A]: C_r(γ) = cn sin 2γ")


HS_MAX = 16.0   # m, the highest sea state at full scale (a survival storm); HS_MAX/λ for a model


class Waves(Strict):
    hs: float = F(0.0, 0.0, HS_MAX, "m", "significant wave height H_1/3 at the vessel's scale (at most "
                  f"{HS_MAX:g} m at full scale: {HS_MAX:g} m/λ on a model, check_environment)")
    tp: float = F(0.75, 0.2, 30.0, "s", "peak period T_p (the thesis' T_s)")
    gamma: float = F(3.3, 1.0, 10.0, "-", "JONSWAP peakedness γ")
    direction_deg: float = F(180.0, -360, 360, "deg", "direction the waves travel toward; 180 = head seas at ψ = 0")
    n_components: int = F(100, 1, 2000, "-", "number of spectral components N")
    omega_min_factor: float = F(0.5, 0.1, 1.0, "-", "lowest frequency / ω_p")
    omega_max_factor: float = F(3.0, 1.0, 10.0, "-", "highest frequency / ω_p")
    wf_motion: bool = True
    drift: bool = True
    rao_surge: float = F(0.5, 0.0, 5.0, "m/m", "WF surge motion per wave amplitude [A]")
    rao_sway: float = F(0.5, 0.0, 5.0, "m/m", "WF sway motion per wave amplitude [A]")
    rao_yaw: float = F(0.02, 0.0, 5.0, "rad/m", "WF yaw per wave amplitude [A]")
    rao_rolloff: float = F(4.0, 0.0, 8.0, "-", "RAO shape 2/(1+(ω/ω_p)^n): the rao_* values hold at ω_p, waves "
                           "much shorter than the hull move it less [A]; 0 = flat")
    drift_coefficient: float = F(700.0, 0.0, 1e9, "N/m^2", "H_W: mean drift force per squared wave amplitude [A] (≈ "
                                                           "½ρgB·R², R² = 0.5)")


class Environment(Strict):
    current: Current = Current()
    wind: Wind = Wind()
    waves: Waves = Waves()


class FaultSettings(Strict):
    """Initial fault state of one sensor (later changed live)."""
    mode: SensorFaultMode = "none"
    magnitude: float = F(0.0, -1e3, 1e3, "", "jump offset / drift rate / noise factor")


class PositionSensor(Strict):
    # What kind of reference it is: only a label for the operator (each one's noise, rate, latency and
    # faults are its own fields); the thesis' laboratory uses cameras.
    kind: Literal["camera", "dgnss", "hpr", "laser"] = "camera"
    rate: float = F(10.0, 0.1, 200.0, "Hz", "update rate (camera ≈10 Hz)")
    noise: float = F(0.01, 0.0, 10.0, "m", "white-noise std per axis")
    delay: float = F(0.0, 0.0, 2.0, "s", "transport delay")
    fault: FaultSettings = FaultSettings()


class HeadingSensor(Strict):
    """A gyrocompass (the heading reference)."""
    rate: float = F(10.0, 0.1, 200.0, "Hz", "update rate")
    noise_deg: float = F(0.2, 0.0, 10.0, "deg", "white-noise std")
    fault: FaultSettings = FaultSettings()


class ImuSensor(Strict):
    rate: float = F(50.0, 1.0, 1000.0, "Hz", "output rate (≤ physics rate; the LN-200 runs 400 Hz raw)")
    accel_noise: float = F(1.18e-3, 0.0, 1.0, "m/s^2", "accelerometer noise std (120 µg)")
    accel_bias: Vec3 = (0.0, 0.0, 0.0)   # constant accelerometer bias [m/s^2]
    gyro_noise: float = F(1e-4, 0.0, 1.0, "rad/s", "rate-gyro noise std")
    gyro_bias: float = F(0.0, -1.0, 1.0, "rad/s", "rate-gyro bias")
    # The LN-200 FIR (f_c = 2 Hz, run forward and backward, E.12-E.13) is zero-phase with a 10 ms delay, i.e.
    # transparent below 2 Hz at this output rate; accel_noise is the noise after it. An optional causal
    # first-order low-pass is offered for experiments (it adds phase lag at the wave frequency).
    lowpass_hz: float = F(0.0, 0.0, 100.0, "Hz", "optional first-order low-pass on the IMU output; 0 = none")
    # False: the VRU (3.32-3.33) follows roll/pitch through its gyros, so gravity is removed exactly;
    # True: it follows only the LF attitude and WF roll/pitch leaks g·φ into the horizontal accelerometers.
    gravity_leak: bool = False
    fault: FaultSettings = FaultSettings()


class WindSensor(Strict):
    """Anemometer: true wind speed and direction (the ship's motion already taken out) [A]."""
    rate: float = F(2.0, 0.1, 50.0, "Hz", "update rate")
    noise: float = F(0.1, 0.0, 5.0, "m/s", "speed noise std")
    noise_deg: float = F(2.0, 0.0, 45.0, "deg", "direction noise std")
    fault: FaultSettings = FaultSettings()


class SensorSettings(Strict):
    position: PositionSensor = PositionSensor()
    heading: HeadingSensor = HeadingSensor()
    imu: ImuSensor = ImuSensor()
    wind: WindSensor = WindSensor()
    # Redundant sensors (docs/theory/sensors.md §6): up to three position references, three gyrocompasses and
    # two anemometers in all. The first of each is the table above; the thesis scenarios have only that one.
    position_extra: list[PositionSensor] = Field([], max_length=2)
    heading_extra: list[HeadingSensor] = Field([], max_length=2)
    wind_extra: list[WindSensor] = Field([], max_length=1)


class InitialState(Strict):
    eta: Vec3 = (0.0, 0.0, 0.0)   # x N [m], y E [m], ψ [rad]
    nu: Vec3 = (0.0, 0.0, 0.0)    # u, v [m/s], r [rad/s]


class ControlSettings(Strict):
    """What the DP system starts with (sim/dp/modes.py and sim/allocation read these)."""
    mode: Mode = "standby"
    setpoint: Vec3 = (0.0, 0.0, 0.0)          # η_sp: N [m], E [m], ψ [rad]
    controller_preset: str = "default"
    observer: Literal["b", "position_only", "none"] = "b"
    reference_model: bool = True
    allocation: AllocationMethod = "rudder"
    alpha_max_deg: float = F(32.0, 0.0, 45.0, "deg", "rudder force-direction sector α_max (7.55)")
    wind_feedforward: bool = True             # the thesis' experiments run without it
    observer_rate_assist: bool = True         # the gyro assist beyond a dead zone; off: Ch. 4's linear observer


class TimedEvent(Strict):
    """A scripted command at time t (e.g. the Ch. 7 sway step at t = 2 s)."""
    t: float = F(0.0, 0.0, 1e6, "s", "simulation time of the event")
    type: Literal["setpoint", "mode", "tau", "actuators"]
    value: dict[str, Any] = {}


class Scenario(Strict):
    name: str
    description: str = ""
    vessel: str = "cybership2"
    simulation: SimulationSettings = SimulationSettings()
    initial: InitialState = InitialState()
    environment: Environment = Environment()
    sensors: SensorSettings = SensorSettings()
    control: ControlSettings = ControlSettings()
    events: list[TimedEvent] = []


# --------------------------------------------------------------------------- loading

def _field_range(model: type[BaseModel], loc: tuple) -> str:
    """The allowed range of the field at loc, from its ge/le metadata."""
    cur: Any = model
    info = None
    for part in loc:
        if isinstance(part, int) or not (isinstance(cur, type) and issubclass(cur, BaseModel)):
            continue
        info = cur.model_fields.get(part)
        if info is None:
            return ""
        ann = info.annotation
        cur = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
        if cur is None:
            args = getattr(ann, "__args__", ())
            cur = next((a for a in args if isinstance(a, type) and issubclass(a, BaseModel)), None)
    if info is None:
        return ""
    lo = hi = None
    for m in info.metadata:
        if isinstance(m, annotated_types.Ge):
            lo = m.ge
        elif isinstance(m, annotated_types.Le):
            hi = m.le
    if lo is None and hi is None:
        return ""
    unit = (info.json_schema_extra or {}).get("unit", "") if isinstance(info.json_schema_extra, dict) else ""
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f" (allowed range [{lo_s}, {hi_s}]{' ' + unit if unit else ''})"


def format_validation_error(err: ValidationError, model: type[BaseModel], source: str = "") -> str:
    lines = []
    for e in err.errors():
        loc = tuple(e["loc"])
        where = ".".join(str(p) for p in loc) or "(root)"
        lines.append(f"{where}: {e['msg']}{_field_range(model, loc)}")
    head = f"{source}: " if source else ""
    return head + "; ".join(lines)


def validate(model: type[BaseModel], data: dict, source: str = "") -> Any:
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err, model, source)) from None


def _read_toml(path: Path) -> dict:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: malformed TOML: {err}") from None
    except UnicodeDecodeError as err:          # a binary file: tomllib decodes before it parses
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start}: {err.reason}); TOML files are text") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot be read: {err.strerror or err}") from None


def load_vessel(name_or_path: str | Path = "cybership2") -> Vessel:
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = VESSEL_DIR / f"{name_or_path}.toml"
    vessel = validate(Vessel, _read_toml(path), str(path))
    check_vessel(vessel, str(path))
    if vessel.hydro is not None and not (path.parent / vessel.hydro).is_file():
        raise ConfigError(f"{path}: hydro: no file '{vessel.hydro}' beside the vessel file (in {path.parent})")
    return vessel


def check_vessel(v: Vessel, source: str = "") -> None:
    """Cross-field checks: the mass matrix M of Lindegaard (2003) eq. (2.66) must be positive definite
    (M = Mᵀ > 0, Fossen (2005) eq. (138)), or ν̇ = M⁻¹(...) has no meaning. Surge is m − X_u̇ > 0 by the
    field ranges; the sway-yaw block [[m − Y_v̇, m x_G − Y_ṙ], [m x_G − N_v̇, I_z − N_ṙ]] is checked here
    (its symmetric part, since Y_ṙ and N_v̇ are given separately)."""
    check_layout(v, source)
    m, a = v.rigid_body, v.added_mass
    m22 = m.mass - a.y_vdot
    m23 = 0.5 * ((m.mass * m.xg - a.y_rdot) + (m.mass * m.xg - a.n_vdot))
    m33 = m.iz - a.n_rdot
    det = m22 * m33 - m23 * m23
    if det <= 0.0:
        raise ConfigError(f"{source}: added_mass: the mass matrix is not positive definite (sway-yaw determinant "
                          f"(m - Y_vdot)(I_z - N_rdot) - (m x_G - Y_rdot)^2 = {det:g} kg^2 m^2, must be > 0); "
                          "check rigid_body.xg, added_mass.y_rdot and added_mass.n_vdot")


def is_cybership_layout(v: Vessel) -> bool:
    """Whether the layout has Cybership II's shape (`Vessel.actuators` exists for it)."""
    try:
        _ = v.actuators
    except ConfigError:
        return False
    return True


def with_thruster(v: Vessel, name: str, **changes: Any) -> Vessel:
    """A copy of `v` whose thruster `name` has `changes`, validated (a dict merges into a nested table, e.g.
    `rudder={"delta_max_deg": 60}`). The units are frozen; this is how a layout is edited."""
    if name not in {t.name for t in v.thrusters}:
        raise ConfigError(f"thrusters: no thruster named '{name}' (allowed: {', '.join(t.name for t in v.thrusters)})")
    units = []
    for t in v.thrusters:
        if t.name == name:
            data = t.model_dump()
            for key, value in changes.items():
                nested = isinstance(value, dict) and isinstance(data.get(key), dict)
                data[key] = {**data[key], **value} if nested else value
            t = validate(type(t), data, f"thrusters.{name}")
        units.append(t)
    return v.model_copy(update={"thrusters": units})


def check_environment(env: Environment, vessel: Vessel, source: str = "environment") -> None:
    """Ranges that follow the vessel's scale: H_s at most HS_MAX at full scale, HS_MAX/λ on a model."""
    hs_max = HS_MAX / vessel.scale
    if env.waves.hs > hs_max * (1.0 + 1e-12):
        raise NotForVessel(f"{source}: waves.hs: {env.waves.hs:g} m is outside the allowed range [0, {hs_max:.4g}] m "
                          f"for {vessel.name} ({HS_MAX:g} m at full scale, λ = {vessel.scale:g})")


def check_layout(v: Vessel, source: str = "") -> None:
    """The thruster layout: unique names, each unit on the hull (within 0.6 L and 0.6 B of the origin, a
    margin for overhangs), forbidden zones that are sectors of less than a full turn."""
    seen: set[str] = set()
    for i, t in enumerate(v.thrusters):
        where = f"{source}: thrusters.{i}"
        if t.name in seen:
            raise ConfigError(f"{where}.name: '{t.name}' is used twice; thruster names must be unique")
        seen.add(t.name)
        lx, ly = 0.6 * v.hull.length, 0.6 * v.hull.beam
        x, y = t.position
        if abs(x) > lx or abs(y) > ly:
            raise ConfigError(f"{where}.position: ({x:g}, {y:g}) m is off the hull (allowed range |x| <= {lx:g} m, "
                              f"|y| <= {ly:g} m: 0.6 L and 0.6 B)")
        for j, (lo, hi) in enumerate(getattr(t, "forbidden_zones_deg", ())):
            if not (-360.0 <= lo < hi <= 360.0 and hi - lo < 360.0):
                raise ConfigError(f"{where}.forbidden_zones_deg.{j}: [{lo:g}, {hi:g}] deg is not a sector "
                                  "(allowed: -360 <= from < to <= 360, to - from < 360)")


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    data = _read_toml(path)
    data.setdefault("name", path.stem)
    scen = validate(Scenario, data, str(path))
    check_scenario(scen, str(path))
    return scen


def check_scenario(scen: Scenario, source: str = "") -> None:
    """Cross-field checks pydantic's per-field ranges cannot express."""
    s = scen.simulation
    ratio = s.control_period / s.dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"{source}: simulation.control_period: must be a whole multiple of simulation.dt "
                          f"({s.dt:g} s), got {s.control_period:g} s")
    if scen.sensors.imu.rate > 1.0 / s.dt + 1e-9:
        raise ConfigError(f"{source}: sensors.imu.rate: must not exceed the physics rate 1/dt = {1/s.dt:g} Hz "
                          f"(allowed range [1, {1/s.dt:g}] Hz)")
    if not (VESSEL_DIR / f"{scen.vessel}.toml").exists():
        raise ConfigError(f"{source}: vessel: unknown vessel '{scen.vessel}' "
                          f"(allowed: {', '.join(sorted(p.stem for p in VESSEL_DIR.glob('*.toml')))})")
    try:
        vessel = load_vessel(scen.vessel)
    except ConfigError as err:
        raise ConfigError(f"{source}: vessel: '{scen.vessel}' is invalid: {err}") from None
    check_environment(scen.environment, vessel, f"{source}: environment")


# --------------------------------------------------------------------------- the catalogue

@dataclass
class Catalog:
    """Every configuration file under config/, validated in full once: the valid scenarios and vessels,
    and the invalid files with their reason (one line each: file, field, allowed range)."""
    scenarios: dict[str, Scenario] = field(default_factory=dict)
    vessels: dict[str, Vessel] = field(default_factory=dict)
    invalid: list[dict] = field(default_factory=list)     # {"kind", "name", "file", "error"}


_catalog: Catalog | None = None


def catalog(refresh: bool = False) -> Catalog:
    """The catalogue of config/ (loaded on first use; refresh=True reads the files again). A bad file
    is skipped (the server logs one line for it, never a traceback) and the others are served; a
    scenario whose vessel is invalid is invalid too, so no session ever meets a bad vessel at creation."""
    global _catalog
    if _catalog is not None and not refresh:
        return _catalog
    cat = Catalog()
    for path in sorted(VESSEL_DIR.glob("*.toml")):
        try:
            cat.vessels[path.stem] = load_vessel(path)
        except ConfigError as err:
            cat.invalid.append({"kind": "vessel", "name": path.stem, "file": _shown(path),
                                "error": str(err).replace(str(path), _shown(path))})
    bad_vessels = {b["name"]: b["error"] for b in cat.invalid}
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        try:
            scen = load_scenario(path)
            if scen.vessel in bad_vessels:
                raise ConfigError(f"{path}: vessel: '{scen.vessel}' is invalid: {bad_vessels[scen.vessel]}")
            cat.scenarios[path.stem] = scen
        except ConfigError as err:
            cat.invalid.append({"kind": "scenario", "name": path.stem, "file": _shown(path),
                                "error": str(err).replace(str(path), _shown(path))})
    _catalog = cat
    return cat


def _shown(path: Path) -> str:
    """The file as a user names it: relative to the repository when it is in it."""
    try:
        return str(path.resolve().relative_to(CONFIG_DIR.parent))
    except ValueError:
        return str(path)
