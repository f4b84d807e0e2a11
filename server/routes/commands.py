"""Commands to a session: POST /api/sessions/{sid}/commands/{type}, one route per type with its typed
body (server/commands.py; the same body plus "type" is a websocket message). All need the session's
control token in the X-Control-Token header."""
from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body
from pydantic import BaseModel

from server.commands import (
    COMMANDS,
    ActuatorsCmd,
    AllocationCmd,
    Cmd,
    EnvironmentCmd,
    FaultCmd,
    GainsCmd,
    JoystickCmd,
    ModeCmd,
    PauseCmd,
    PresetCmd,
    ResumeCmd,
    SensorCmd,
    SetpointCmd,
    SpeedCmd,
    StepCmd,
    ThrusterCmd,
    canonical,
)
from server.deps import ControlledSession, ServicesDep, SessionDep
from server.errors import CommandError, responses

router = APIRouter(prefix="/api/sessions/{sid}/commands", tags=["commands"],
                   responses=responses(401, 403, 404, 409, 422, 429, 503, 504))

# The commands whose fields all have defaults: their body may be left out.
PauseBody = Annotated[PauseCmd, Body(default_factory=PauseCmd)]
ResumeBody = Annotated[ResumeCmd, Body(default_factory=ResumeCmd)]
StepBody = Annotated[StepCmd, Body(default_factory=StepCmd)]
SpeedBody = Annotated[SpeedCmd, Body(default_factory=SpeedCmd)]


class CommandReply(BaseModel):
    ok: bool = True
    result: Any = None
    step: int
    t: float
    mode: str


async def run(svc: ServicesDep, rec: ControlledSession, kind: str, body: Cmd) -> CommandReply:
    cmd = svc.presets.resolve(canonical(kind, body))
    out = await svc.engine.command(rec, cmd)
    return CommandReply(**out)


@router.post("/mode")
async def mode(body: ModeCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Request an operating mode; 409 with the reason when refused (e.g. no position fix yet)."""
    return await run(svc, rec, "mode", body)


@router.post("/setpoint")
async def setpoint(body: SetpointCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Position and heading setpoint of the automatic modes."""
    return await run(svc, rec, "setpoint", body)


@router.post("/gains")
async def gains(body: GainsCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Change gains of one group (ranges: GET /api/sessions/{sid}/gains)."""
    return await run(svc, rec, "gains", body)


@router.post("/preset")
async def preset(body: PresetCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Apply a named gain set: the DP system's or one saved with POST /api/presets."""
    return await run(svc, rec, "preset", body)


@router.post("/allocation")
async def allocation(body: AllocationCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Switch the thrust allocation method (refused on an A/B twin)."""
    return await run(svc, rec, "allocation", body)


@router.post("/joystick")
async def joystick(body: JoystickCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Joystick deflection per axis, each in [-1, 1] of the axis' thrust capacity."""
    return await run(svc, rec, "joystick", body)


@router.post("/actuators")
async def actuators(body: ActuatorsCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Direct actuator set-points (standby): shaft speeds [rev/s] and rudder angles [deg]."""
    return await run(svc, rec, "actuators", body)


@router.post("/environment")
async def environment(body: EnvironmentCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Change current, wind or waves; only the given fields change."""
    return await run(svc, rec, "environment", body)


@router.post("/fault")
async def fault(body: FaultCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Inject or clear a sensor, thruster or rudder fault."""
    return await run(svc, rec, "fault", body)


@router.post("/sensor")
async def sensor(body: SensorCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Select or deselect a position reference, gyrocompass or anemometer for DP (409 when not fitted)."""
    return await run(svc, rec, "sensor", body)


@router.post("/thruster")
async def thruster(body: ThrusterCmd, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Enable or disable a thruster for DP; the allocation and the capacity follow."""
    return await run(svc, rec, "thruster", body)


@router.post("/pause")
async def pause(body: PauseBody, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Stop the session's clock (a frame a second keeps coming)."""
    return await run(svc, rec, "pause", body)


@router.post("/resume")
async def resume(body: ResumeBody, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Restart the clock from now."""
    return await run(svc, rec, "resume", body)


@router.post("/step")
async def step(body: StepBody, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Take n physics steps while paused (409 while running)."""
    return await run(svc, rec, "step", body)


@router.post("/speed")
async def speed(body: SpeedBody, rec: ControlledSession, svc: ServicesDep) -> CommandReply:
    """Simulated seconds per wall-clock second, in [0.1, 20]."""
    return await run(svc, rec, "speed", body)


@router.post("/{kind}", include_in_schema=False)
async def unknown(kind: str, rec: SessionDep) -> None:
    raise CommandError(404, f"type: unknown command type {kind!r} (allowed: {', '.join(COMMANDS)})")
