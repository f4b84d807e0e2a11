"""The command vocabulary of a session: pydantic models (REST body = websocket message without "type").

`parse_command(type, data)` validates a command (a websocket message) and `canonical(type, model)`
gives its canonical dict, the form stored in the event log; the REST routes get the model from
FastAPI and call `canonical` too. Refusals are `server.errors.CommandError` (HTTP status + a
message naming the field and the allowed range). Applying a command to a simulation lives in
server/session.py, shared with the replay.
"""
from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)

from server.errors import CommandError, validation_detail
from server.presets import check_gain_set
from sim.config import Current, F, Waves, Wind
from sim.names import (
    FAULT_TARGETS,
    THRUSTERS,
    AllocationMethod,
    FaultMode,
    GainGroup,
    Mode,
    SensorName,
    fault_modes_of,
)
from sim.simulation import LOSS_RANGE, MAX_RAMP_S

MAX_RATE = 50.0   # Hz, cap on a client's frame rate (10-20 Hz for the console, up to 50 Hz for the 3D view)


def _whole(v: Any) -> Any:
    """JSON Schema's integer is any number without a fraction (2.0 included); a boolean is none."""
    return int(v) if isinstance(v, float) and v.is_integer() and abs(v) < 2**63 else v


Int = Annotated[int, BeforeValidator(_whole)]


class Cmd(BaseModel):
    # Unknown keys are typos; NaN/inf never reach the simulation; strict: a number is never a boolean or a
    # string ("1.5"), as the OpenAPI schema says (vectors are therefore lists: strict tuples refuse them).
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class ModeCmd(Cmd):
    """Request an operating mode; refused (409, with the reason) when its sensors are not there."""
    mode: Mode


class SetpointCmd(Cmd):
    """Position and heading setpoint of the automatic modes (the reference model smooths the step)."""
    north: float = F(..., -1000.0, 1000.0, "m", "setpoint north")
    east: float = F(..., -1000.0, 1000.0, "m", "setpoint east")
    heading_deg: float = F(0.0, -360.0, 360.0, "deg", "setpoint heading")


# The DP system's gain schema ({group: JSON schema}), once a worker reported it (server/app.py): the types
# of a gains command are checked against it here, its ranges by the DP system (so a refusal is logged).
GAIN_SCHEMA: dict = {}


class GainsCmd(Cmd):
    """Change gains of one group; each value is range-checked against the DP system's gain schema."""
    group: GainGroup
    values: dict[str, Any] = Field(max_length=64)

    @model_validator(mode="after")
    def _typed(self) -> GainsCmd:
        try:
            check_gain_set({self.group: self.values}, GAIN_SCHEMA or None, ranges=False, prefix="")
        except CommandError as err:
            raise ValueError(err.message) from None
        return self


class PresetCmd(Cmd):
    """Apply a named gain set: one of the DP system's presets or one saved with POST /api/presets."""
    name: str = Field(..., min_length=1, max_length=64)


class AllocationCmd(Cmd):
    """Switch the thrust allocation method (and the rudder sector α_max)."""
    method: AllocationMethod
    alpha_max_deg: float | None = F(None, 0.0, 45.0, "deg", "rudder force-direction sector α_max (7.55)")


class JoystickCmd(Cmd):
    """Joystick deflection per axis, each a fraction of the thrust capacity on that axis."""
    surge: float = F(0.0, -1.0, 1.0, "", "surge force, fraction of capacity")
    sway: float = F(0.0, -1.0, 1.0, "", "sway force, fraction of capacity")
    yaw: float = F(0.0, -1.0, 1.0, "", "yaw moment, fraction of capacity")


Omega = Annotated[float, Field(ge=-1000.0, le=1000.0)]
Delta = Annotated[float, Field(ge=-90.0, le=90.0)]


class ActuatorsCmd(Cmd):
    """Direct actuator set-points (standby): shaft speeds and rudder angles."""
    omega: list[Omega] = Field(min_length=1, max_length=16, json_schema_extra={"unit": "rev/s"},
                               description="shaft speeds, one per thruster in the vessel's order (Cybership II: "
                                           "port, starboard, bow); the count and each limit are the vessel's, checked "
                                           "on apply")
    delta_deg: list[Delta] | None = Field(None, max_length=16, json_schema_extra={"unit": "deg"},
                                          description="rudder angles, one per rudder (Cybership II: port, starboard); "
                                                      "omitted: all 0")
    alpha_deg: list[float] | None = Field(None, max_length=16, json_schema_extra={"unit": "deg"},
                                          description="azimuth angles, one per azimuth thruster; omitted: as they are")


def _partial(model: type[BaseModel]) -> type[Cmd]:
    """`model` with every field optional (a change names only what changes), ranges and types kept."""
    fields = {}
    for name, info in model.model_fields.items():
        ann = Int if info.annotation is int else info.annotation
        fields[name] = (ann, Field(None, ge=_bound(info, "ge"), le=_bound(info, "le"), description=info.description,
                                   json_schema_extra=info.json_schema_extra))
    return create_model(f"{model.__name__}Change", __base__=Cmd, __doc__=f"A change of {model.__name__.lower()} "
                        "(only the fields given change).", **fields)


def _bound(info, kind: str) -> float | None:
    return next((getattr(m, kind) for m in info.metadata if hasattr(m, kind)), None)


def _not_null(schema: dict) -> None:
    """The fields of a partial change may be left out but are never null (the schema says so)."""
    for p in schema.get("properties", {}).values():
        options = p.pop("anyOf", None)
        if options:
            p.update(next(o for o in options if o.get("type") != "null"))
        p.pop("default", None)


CurrentChange, WindChange, WavesChange = _partial(Current), _partial(Wind), _partial(Waves)
for _m in (CurrentChange, WindChange, WavesChange):
    _m.model_config["json_schema_extra"] = _not_null
    _m.model_rebuild(force=True)


def _at() -> Any:
    return F(None, 0.0, 1e6, "s", "simulation time to do it at (the session's timeline); now when omitted")


class EnvironmentCmd(Cmd):
    """Change current, wind or waves (partial: only the given fields change), at once or ramped over
    ramp_s seconds (computed in the simulation, step by step), now or at a simulation time `at`."""
    # At least one of the parts (ramp_s and at alone change nothing).
    model_config = ConfigDict(json_schema_extra=lambda s: (_not_null(s), s.update(
        anyOf=[{"required": [p]} for p in ("current", "wind", "waves")])))
    # Merged into the session's environment and checked as a whole by Simulation.set_environment.
    current: CurrentChange | None = None
    wind: WindChange | None = None
    waves: WavesChange | None = None
    ramp_s: float = F(0.0, 0.0, MAX_RAMP_S, "s", "ramp the change over this time (0 = a step)")
    at: float | None = _at()

    @field_validator("current", "wind", "waves", mode="before")
    @classmethod
    def _given(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("must be an object of the fields to change (leave the key out to change nothing)")
        return v

    @field_validator("at", mode="before")
    @classmethod
    def _at_given(cls, v: Any) -> Any:
        if v is None:
            raise ValueError("must be a simulation time in seconds (leave the key out for now)")
        return v


# The fault modes each kind of target has (sim.names.fault_modes_of, Simulation.set_fault): the catalogue.
FAULT_MODES_OF: dict[tuple[str, ...], tuple[str, ...]] = {}
for _t in FAULT_TARGETS:
    _key = next((k for k, v in FAULT_MODES_OF.items() if v == fault_modes_of(_t)), None)
    if _key is None:
        FAULT_MODES_OF[(_t,)] = fault_modes_of(_t)
    else:
        FAULT_MODES_OF[(*_key, _t)] = FAULT_MODES_OF.pop(_key)


def _fault_schema(s: dict) -> None:
    s["oneOf"] = [{"properties": {"target": {"enum": list(ts)}, "mode": {"enum": [m for m in ms if m != "loss"]}}}
                  for ts, ms in FAULT_MODES_OF.items()]
    s["oneOf"].append({"properties": {"target": {"enum": list(THRUSTERS)}, "mode": {"const": "loss"},
                                      "magnitude": {"exclusiveMinimum": LOSS_RANGE[0], "maximum": LOSS_RANGE[1]}},
                       "required": ["magnitude"]})


class FaultCmd(Cmd):
    """Inject or clear a fault, now or at a simulation time `at`: sensors drop out, freeze, jump, drift or get
    noisy; thrusters trip, lose thrust (magnitude: the share lost, in (0, 1]) or run away to full thrust
    (magnitude < 0: astern); rudders stick."""
    model_config = ConfigDict(json_schema_extra=_fault_schema)
    target: str = Field(min_length=1, max_length=40, pattern=r"^[a-z][a-z0-9_]*$",
                        description="a sensor, the IMU, a thruster of the session's vessel or its rudder "
                                    "('<thruster>_rudder'); Cybership II: " + ", ".join(FAULT_TARGETS))
    mode: FaultMode
    magnitude: float = F(0.0, -1000.0, 1000.0, "", "jump offset / drift rate / noise factor")
    at: float | None = _at()

    @model_validator(mode="after")
    def _mode_of_target(self) -> FaultCmd:
        modes = fault_modes_of(self.target)
        if self.mode not in modes:
            raise ValueError(f"mode: {self.mode!r} is not a fault of {self.target} (allowed: {', '.join(modes)})")
        lo, hi = LOSS_RANGE
        if self.mode == "loss" and not lo < self.magnitude <= hi:
            raise ValueError(f"magnitude: {self.magnitude:g} is outside the allowed range ({lo:g}, {hi:g}] "
                             "(the share of thrust lost)")
        return self


class MessageCmd(Cmd):
    """The instructor's message to the trainee, shown on the console (now, or at a simulation time `at`)."""
    text: str = Field(..., min_length=1, max_length=500, description="the message")
    at: float | None = _at()


class AckCmd(Cmd):
    """Acknowledge an alarm (by the key the console shows it under); recorded in the session's log."""
    key: str = Field(..., min_length=1, max_length=300, pattern=r"^[^\x00-\x1f\x7f]+$",
                     description="the alarm's key as the console shows it, e.g. trip-port, pos-dev, or gnc: and the "
                                 "DP system's alarm text")
    text: str = Field("", max_length=300, description="the alarm's text as the operator saw it")


class ControlCmd(Cmd):
    """Who steers the session: the instructor takes control (the trainee's commands are refused) or hands
    it back. The instructor's token only."""
    holder: Literal["instructor", "trainee"]


class SensorCmd(Cmd):
    """Select or deselect a position reference, gyrocompass or anemometer for DP (409 when not fitted)."""
    name: SensorName
    selected: bool


class ThrusterCmd(Cmd):
    """Enable or disable a thruster for DP: the allocation drops it (or takes it back) in the next control period."""
    name: str = Field(min_length=1, max_length=32, pattern=r"^[a-z][a-z0-9_]*$",
                      description="a thruster of the session's vessel (Cybership II: port, starboard, bow)")
    enabled: bool


class PauseCmd(Cmd):
    """Stop the session's clock (the state frames go on, once a second)."""


class ResumeCmd(Cmd):
    """Restart the clock from now (nothing is skipped or repeated)."""


class StepCmd(Cmd):
    """Take n physics steps while paused."""
    n: Int = F(1, 1, 250, "steps", "physics steps to take while paused")


class SpeedCmd(Cmd):
    """Simulated seconds per wall-clock second."""
    factor: float = F(1.0, 0.1, 20.0, "x", "simulated seconds per wall-clock second")


COMMANDS: dict[str, type[Cmd]] = {
    "mode": ModeCmd, "setpoint": SetpointCmd, "gains": GainsCmd, "preset": PresetCmd,
    "allocation": AllocationCmd, "joystick": JoystickCmd, "actuators": ActuatorsCmd,
    "environment": EnvironmentCmd, "fault": FaultCmd, "sensor": SensorCmd, "thruster": ThrusterCmd,
    "pause": PauseCmd, "resume": ResumeCmd, "step": StepCmd, "speed": SpeedCmd,
    "message": MessageCmd, "ack": AckCmd, "control": ControlCmd,
}
# Commands that need the DP system (sim.modes.DPSystem) attached to the simulation.
NEEDS_DP = frozenset({"mode", "setpoint", "gains", "preset", "allocation", "sensor", "thruster"})
# Commands of the real-time loop only: they never change what the simulation computes.
REALTIME_ONLY = frozenset({"pause", "resume", "step", "speed"})
# Commands that are only recorded (who acknowledged what, who has control): never replayed.
LOG_ONLY = frozenset({"ack", "control"})
NOT_SIMULATION = REALTIME_ONLY | LOG_ONLY
# Commands only the instructor may send; and the ones a trainee may still send while the instructor has control.
INSTRUCTOR_ONLY = frozenset({"message", "control"})
WHILE_INSTRUCTOR_HAS_CONTROL = frozenset({"ack"})


def parse_command(kind: str, data: Any) -> dict:
    """Validate one command (a websocket message without "type"); its canonical dict."""
    model = COMMANDS.get(kind)
    if model is None:
        raise CommandError(400, f"type: unknown command type {kind!r} (allowed: {', '.join(COMMANDS)})")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise CommandError(422, f"{kind}: the body must be a JSON object, got {type(data).__name__}")
    try:
        cmd = model.model_validate(data)
    except ValidationError as err:
        raise CommandError(422, validation_detail(err, model)) from None
    return canonical(kind, cmd)


def canonical(kind: str, cmd: Cmd) -> dict:
    """{"type": kind, **fields} with defaults filled in: the form of the event log."""
    if isinstance(cmd, EnvironmentCmd) and not any(v is not None for v in (cmd.current, cmd.wind, cmd.waves)):
        raise CommandError(422, "environment: give at least one of current, wind, waves")
    out = {"type": kind, **cmd.model_dump(mode="json", exclude_none=kind == "environment")}
    # The log keeps the form of earlier versions when the new options are not used.
    if "at" in out and out["at"] is None:
        del out["at"]
    if out.get("ramp_s", None) == 0.0:
        del out["ramp_s"]
    return out


class SubscribeMsg(Cmd):
    """Websocket only: change this connection's frame rate."""
    rate: float = F(20.0, 0.5, MAX_RATE, "Hz", "state frames per second for this client")


class TwinRunSpec(Cmd):
    """How one run of the twin allocates thrust (sim.twin.TwinRun, strict)."""
    allocation: AllocationMethod
    alpha_max_deg: float | None = F(None, 0.0, 45.0, "deg",
                                    "rudder force-direction sector α_max (7.55); the scenario's when omitted")


class TwinSpec(Cmd):
    a: TwinRunSpec
    b: TwinRunSpec


class CreateSession(Cmd):
    """A new session of a scenario and seed, optionally an A/B twin."""
    scenario: str | None = Field(None, max_length=200,
                                 description="scenario name (GET /api/scenarios); the server default if omitted")
    seed: Int = F(1, 0, 2**53 - 1, "", "seed of all random streams (a JSON number stays exact up to 2^53)")
    twin: TwinSpec | None = Field(None, description="A/B twin: two runs of this scenario and seed that differ "
                                                    "only in the allocation (server/twin.py)")
    exercise: str | None = Field(None, max_length=200, description="start an exercise (GET /api/exercises): its "
                                 "scenario and seed (unless given) and its timeline")
    trainee: str | None = Field(None, min_length=1, max_length=80, description="the trainee's name, for the "
                                "instructor's page")
