"""The command vocabulary of a session: pydantic models (REST body = websocket message without "type").

`parse_command(type, data)` validates a command and returns its canonical dict (the form stored in the
event log); `CommandError` carries the HTTP status and a message that names the field and the allowed
range. Applying a command to a simulation lives in server/session.py, shared with the replay.
"""
from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from sim.config import F, format_validation_error
from sim.twin import TwinConfig

GROUPS = ("observer", "controller", "reference", "allocation")
MODES = ("standby", "joystick", "joystick_heading", "auto_heading", "auto_position")
FAULT_TARGETS = ("position", "heading", "imu", "port", "starboard", "bow", "port_rudder", "starboard_rudder")
FAULT_MODES = ("none", "trip", "stuck", "dropout", "freeze", "jump", "drift", "noisy")
MAX_RATE = 50.0   # Hz, cap on a client's frame rate (console.md §5: 10-20 Hz, 3D view up to 50 Hz)


class CommandError(Exception):
    """A refused command: HTTP status + a message naming the field and the allowed range."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


class Cmd(BaseModel):
    # Unknown keys are typos; NaN/inf never reach the simulation.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ModeCmd(Cmd):
    mode: Literal["standby", "joystick", "joystick_heading", "auto_heading", "auto_position"]


class SetpointCmd(Cmd):
    north: float = F(..., -1000.0, 1000.0, "m", "setpoint north")
    east: float = F(..., -1000.0, 1000.0, "m", "setpoint east")
    heading_deg: float = F(0.0, -360.0, 360.0, "deg", "setpoint heading")


class GainsCmd(Cmd):
    group: Literal["observer", "controller", "reference", "allocation"]
    values: dict[str, Any]   # ranges are the DP system's (gain_schema), checked there; finiteness here

    @field_validator("values")
    @classmethod
    def _finite(cls, values: dict) -> dict:
        for name, v in values.items():
            if isinstance(v, bool | str) or (isinstance(v, int | float) and math.isfinite(v)):
                continue
            if isinstance(v, list) and all(isinstance(x, int | float) and not isinstance(x, bool)
                                           and math.isfinite(x) for x in v):
                continue
            raise ValueError(f"{name}: must be a finite number, a list of finite numbers, a boolean or a name, got {v!r}")
        return values


class PresetCmd(Cmd):
    name: str = Field(..., min_length=1, max_length=64)


class AllocationCmd(Cmd):
    method: Literal["pinv", "qp", "rudder"]
    alpha_max_deg: float | None = F(None, 0.0, 45.0, "deg", "rudder force-direction sector α_max (7.55)")


class JoystickCmd(Cmd):
    surge: float = F(0.0, -1.0, 1.0, "", "surge force, fraction of capacity")
    sway: float = F(0.0, -1.0, 1.0, "", "sway force, fraction of capacity")
    yaw: float = F(0.0, -1.0, 1.0, "", "yaw moment, fraction of capacity")


Omega = Annotated[float, Field(ge=-1000.0, le=1000.0)]
Delta = Annotated[float, Field(ge=-90.0, le=90.0)]


class ActuatorsCmd(Cmd):
    omega: tuple[Omega, Omega, Omega]   # rev/s: port, starboard, bow (limits of the vessel checked on apply)
    delta_deg: tuple[Delta, Delta] = (0.0, 0.0)   # deg: port, starboard rudder


class EnvironmentCmd(Cmd):
    # Partial sub-models of sim.config.Environment; merged and range-checked by Simulation.set_environment.
    current: dict[str, Any] | None = None
    wind: dict[str, Any] | None = None
    waves: dict[str, Any] | None = None


class FaultCmd(Cmd):
    target: Literal["position", "heading", "imu", "port", "starboard", "bow", "port_rudder", "starboard_rudder"]
    mode: Literal["none", "trip", "stuck", "dropout", "freeze", "jump", "drift", "noisy"]
    magnitude: float = F(0.0, -1000.0, 1000.0, "", "jump offset / drift rate / noise factor")


class PauseCmd(Cmd):
    pass


class ResumeCmd(Cmd):
    pass


class StepCmd(Cmd):
    n: int = F(1, 1, 250, "steps", "physics steps to take while paused")


class SpeedCmd(Cmd):
    factor: float = F(1.0, 0.1, 20.0, "x", "simulated seconds per wall-clock second")


COMMANDS: dict[str, type[Cmd]] = {
    "mode": ModeCmd, "setpoint": SetpointCmd, "gains": GainsCmd, "preset": PresetCmd,
    "allocation": AllocationCmd, "joystick": JoystickCmd, "actuators": ActuatorsCmd,
    "environment": EnvironmentCmd, "fault": FaultCmd, "pause": PauseCmd, "resume": ResumeCmd,
    "step": StepCmd, "speed": SpeedCmd,
}
# Commands that need the DP system (sim.modes.DPSystem) attached to the simulation.
NEEDS_DP = frozenset({"mode", "setpoint", "gains", "preset", "allocation"})
# Commands of the real-time loop only: they never change what the simulation computes.
REALTIME_ONLY = frozenset({"pause", "resume", "step", "speed"})


def parse_command(kind: str, data: Any) -> dict:
    """Validate one command; returns {"type": kind, **fields} with defaults filled in."""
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
        raise CommandError(422, format_validation_error(err, model).replace("Value error, ", "")) from None
    if kind == "environment" and not any(v is not None for v in (cmd.current, cmd.wind, cmd.waves)):
        raise CommandError(422, "environment: give at least one of current, wind, waves")
    out = {"type": kind, **cmd.model_dump(mode="json")}
    if kind == "environment":
        out = {k: v for k, v in out.items() if v is not None}
    return out


class SubscribeMsg(Cmd):
    rate: float = F(20.0, 0.5, MAX_RATE, "Hz", "state frames per second for this client")


class CreateSession(Cmd):
    scenario: str | None = Field(None, description="scenario name (GET /api/scenarios); the server default if omitted")
    seed: int = F(1, 0, 2**63 - 1, "", "seed of all random streams")
    twin: TwinConfig | None = Field(None, description="A/B twin: two runs of this scenario and seed that differ "
                                                      "only in the allocation (server/twin.py)")


def validation_message(err: ValidationError, model: type[BaseModel]) -> str:
    return format_validation_error(err, model)
