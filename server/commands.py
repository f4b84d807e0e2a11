"""The command vocabulary of a session: pydantic models (REST body = websocket message without "type").

`parse_command(type, data)` validates a command (a websocket message) and `canonical(type, model)`
gives its canonical dict, the form stored in the event log; the REST routes get the model from
FastAPI and call `canonical` too. Refusals are `server.errors.CommandError` (HTTP status + a
message naming the field and the allowed range). Applying a command to a simulation lives in
server/session.py, shared with the replay.
"""
from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from server.errors import CommandError, validation_detail
from sim.config import F
from sim.names import AllocationMethod, FaultMode, FaultTarget, GainGroup, Mode
from sim.twin import TwinConfig

MAX_RATE = 50.0   # Hz, cap on a client's frame rate (10-20 Hz for the console, up to 50 Hz for the 3D view)


class Cmd(BaseModel):
    # Unknown keys are typos; NaN/inf never reach the simulation.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ModeCmd(Cmd):
    """Request an operating mode; refused (409, with the reason) when its sensors are not there."""
    mode: Mode


class SetpointCmd(Cmd):
    """Position and heading setpoint of the automatic modes (the reference model smooths the step)."""
    north: float = F(..., -1000.0, 1000.0, "m", "setpoint north")
    east: float = F(..., -1000.0, 1000.0, "m", "setpoint east")
    heading_deg: float = F(0.0, -360.0, 360.0, "deg", "setpoint heading")


class GainsCmd(Cmd):
    """Change gains of one group; each value is range-checked against the DP system's gain schema."""
    group: GainGroup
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
            raise ValueError(f"{name}: must be a finite number, a list of finite numbers, a boolean or a name, got "
                             f"{v!r}")
        return values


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
    omega: tuple[Omega, Omega, Omega]   # rev/s: port, starboard, bow (limits of the vessel checked on apply)
    delta_deg: tuple[Delta, Delta] = (0.0, 0.0)   # deg: port, starboard rudder


class EnvironmentCmd(Cmd):
    """Change current, wind or waves (partial: only the given fields change)."""
    # Partial sub-models of sim.config.Environment; merged and range-checked by Simulation.set_environment.
    current: dict[str, Any] | None = None
    wind: dict[str, Any] | None = None
    waves: dict[str, Any] | None = None


class FaultCmd(Cmd):
    """Inject or clear a fault: sensors drop out, freeze, jump, drift or get noisy; thrusters trip; rudders stick."""
    target: FaultTarget
    mode: FaultMode
    magnitude: float = F(0.0, -1000.0, 1000.0, "", "jump offset / drift rate / noise factor")


class PauseCmd(Cmd):
    """Stop the session's clock (the state frames go on, once a second)."""


class ResumeCmd(Cmd):
    """Restart the clock from now (nothing is skipped or repeated)."""


class StepCmd(Cmd):
    """Take n physics steps while paused."""
    n: int = F(1, 1, 250, "steps", "physics steps to take while paused")


class SpeedCmd(Cmd):
    """Simulated seconds per wall-clock second."""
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
    out = {"type": kind, **cmd.model_dump(mode="json")}
    if kind == "environment":
        out = {k: v for k, v in out.items() if v is not None}
    return out


class SubscribeMsg(Cmd):
    """Websocket only: change this connection's frame rate."""
    rate: float = F(20.0, 0.5, MAX_RATE, "Hz", "state frames per second for this client")


class CreateSession(Cmd):
    """A new session of a scenario and seed, optionally an A/B twin."""
    scenario: str | None = Field(None, description="scenario name (GET /api/scenarios); the server default if omitted")
    seed: int = F(1, 0, 2**63 - 1, "", "seed of all random streams")
    twin: TwinConfig | None = Field(None, description="A/B twin: two runs of this scenario and seed that differ "
                                                      "only in the allocation (server/twin.py)")
