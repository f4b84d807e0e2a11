"""Commands to a session: POST /api/sessions/{sid}/commands/{type}, one route per type with its typed
body (server/commands.py; the same body plus "type" is a websocket message). All need the session's
control token in the X-Control-Token header, or the instructor's; message and control need the
instructor's, and while the instructor has control only the trainee's acknowledgements pass."""
from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body
from pydantic import BaseModel

from server.commands import (
    COMMANDS,
    AckCmd,
    ActuatorsCmd,
    AllocationCmd,
    Cmd,
    ControlCmd,
    EnvironmentCmd,
    FaultCmd,
    GainsCmd,
    JoystickCmd,
    MessageCmd,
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
from server.deps import AsInstructor, ControlledSession, ServicesDep, SessionDep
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


async def run(svc: ServicesDep, rec: ControlledSession, kind: str, body: Cmd, instructor: bool) -> CommandReply:
    cmd = svc.presets.resolve(canonical(kind, body))
    out = await svc.engine.command(rec, cmd, instructor)
    return CommandReply(**out)


@router.post("/mode")
async def mode(body: ModeCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Request an operating mode; 409 with the reason when refused (e.g. no position fix yet)."""
    return await run(svc, rec, "mode", body, who)


@router.post("/setpoint")
async def setpoint(body: SetpointCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Position and heading setpoint of the automatic modes."""
    return await run(svc, rec, "setpoint", body, who)


@router.post("/gains")
async def gains(body: GainsCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Change gains of one group (ranges: GET /api/sessions/{sid}/gains)."""
    return await run(svc, rec, "gains", body, who)


@router.post("/preset")
async def preset(body: PresetCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Apply a named gain set: the DP system's or one saved with POST /api/presets."""
    return await run(svc, rec, "preset", body, who)


@router.post("/allocation")
async def allocation(body: AllocationCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Switch the thrust allocation method (refused on an A/B twin)."""
    return await run(svc, rec, "allocation", body, who)


@router.post("/joystick")
async def joystick(body: JoystickCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Joystick deflection per axis, each in [-1, 1] of the axis' thrust capacity."""
    return await run(svc, rec, "joystick", body, who)


@router.post("/actuators")
async def actuators(body: ActuatorsCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Direct actuator set-points (standby): shaft speeds [rev/s] and rudder angles [deg]."""
    return await run(svc, rec, "actuators", body, who)


@router.post("/environment")
async def environment(body: EnvironmentCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Change current, wind or waves; only the given fields change."""
    return await run(svc, rec, "environment", body, who)


@router.post("/fault")
async def fault(body: FaultCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Inject or clear a sensor, thruster or rudder fault."""
    return await run(svc, rec, "fault", body, who)


@router.post("/sensor")
async def sensor(body: SensorCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Select or deselect a position reference, gyrocompass or anemometer for DP (409 when not fitted)."""
    return await run(svc, rec, "sensor", body, who)


@router.post("/thruster")
async def thruster(body: ThrusterCmd, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Enable or disable a thruster for DP; the allocation and the capacity follow."""
    return await run(svc, rec, "thruster", body, who)


@router.post("/pause")
async def pause(body: PauseBody, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Stop the session's clock (a frame a second keeps coming)."""
    return await run(svc, rec, "pause", body, who)


@router.post("/resume")
async def resume(body: ResumeBody, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Restart the clock from now."""
    return await run(svc, rec, "resume", body, who)


@router.post("/step")
async def step(body: StepBody, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Take n physics steps while paused (409 while running)."""
    return await run(svc, rec, "step", body, who)


@router.post("/speed")
async def speed(body: SpeedBody, rec: ControlledSession, svc: ServicesDep,
               who: AsInstructor) -> CommandReply:
    """Simulated seconds per wall-clock second, in [0.1, 20]."""
    return await run(svc, rec, "speed", body, who)


@router.post("/message")
async def message(body: MessageCmd, rec: ControlledSession, svc: ServicesDep, who: AsInstructor) -> CommandReply:
    """The instructor's message to the trainee's console, now or at a simulation time (instructor only)."""
    return await run(svc, rec, "message", body, who)


@router.post("/ack")
async def ack(body: AckCmd, rec: ControlledSession, svc: ServicesDep, who: AsInstructor) -> CommandReply:
    """Acknowledge an alarm; recorded in the session's log with the time and who (trainee or instructor)."""
    return await run(svc, rec, "ack", body, who)


@router.post("/control")
async def control(body: ControlCmd, rec: ControlledSession, svc: ServicesDep, who: AsInstructor) -> CommandReply:
    """The instructor takes control of the session (the trainee's commands are then refused, 409) or hands
    it back (instructor only, 403 otherwise)."""
    return await run(svc, rec, "control", body, who)


@router.post("/{kind}", include_in_schema=False)
async def unknown(kind: str, rec: SessionDep) -> None:
    raise CommandError(404, f"type: unknown command type {kind!r} (allowed: {', '.join(COMMANDS)})")
