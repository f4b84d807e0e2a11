"""The instructor's routes: who they are, the exercises to start, the fault catalogue
(docs/architecture.md "Instructor"). Taking control, messages and scheduled faults are commands
(server/routes/commands.py)."""
from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from pydantic import BaseModel, Field

from server.deps import Instructor, ServicesDep
from server.errors import CommandError, responses
from sim.config import catalog
from sim.names import FAULT_TARGETS, RUDDERS, SENSOR_NAMES, THRUSTER_FAULT_MODES, THRUSTERS, fault_modes_of

router = APIRouter(tags=["instructor"])

# What the magnitude of a sensor fault means (sim/plant/sensors.py), per target.
MAGNITUDE = {"position": "jump: offset north [m]; drift: rate [m/s]; noisy: noise × factor",
             "heading": "jump: offset [deg]; drift: rate [deg/s]; noisy: noise × factor",
             "imu": "jump/drift: accelerometer offset [m/s²] / rate; noisy: noise × factor",
             "wind": "jump/drift: speed offset [m/s] / rate; noisy: noise × factor"}
MAGNITUDE |= {f"{base}{k}": MAGNITUDE[base] for base in ("position", "heading") for k in (2, 3)}
MAGNITUDE["wind2"] = MAGNITUDE["wind"]
THRUSTER_MAGNITUDE = "loss: share of thrust lost, in (0, 1]; runaway: < 0 astern"
MAGNITUDE |= {t: THRUSTER_MAGNITUDE for t in THRUSTERS}
KIND_LABEL = {"thruster": "Thrusters", "rudder": "Rudders", "sensor": "Sensors"}


class InstructorInfo(BaseModel):
    instructor: bool = True


class FaultEntry(BaseModel):
    target: str
    kind: str = Field(description="thruster, rudder or sensor")
    modes: list[str] = Field(description="the fault modes of this target; none clears the fault")
    magnitude: str | None = Field(None, description="what the magnitude means, when it is used")


class ExerciseInfo(BaseModel):
    name: str
    valid: bool = True
    title: str = ""
    description: str = ""
    scenario: str | None = None
    seed: int | None = None
    objectives: dict | None = None
    timeline: list[dict] | None = None
    file: str | None = None
    error: str | None = Field(None, description="why the file was skipped: file, field, reason")


@router.get("/api/instructor", responses=responses(401, 403))
async def whoami(_: Instructor) -> InstructorInfo:
    """200 when the X-Control-Token is the instructor's (the instructor page checks its token with it)."""
    return InstructorInfo()


NAME = r"^[A-Za-z0-9_-]+$"


@router.get("/api/faults", responses=responses(404, 409, 422))
async def faults(svc: ServicesDep,
                 session: Annotated[str | None, Query(max_length=32, pattern=NAME,
                                                      description="a running session: its vessel's thrusters")] = None,
                 vessel: Annotated[str | None, Query(max_length=64, pattern=NAME,
                                                     description="a vessel file (config/vessels/*.toml)")] = None,
                 ) -> list[FaultEntry]:
    """The fault catalogue: every target the simulation can fail and its modes (sim.names). The thrusters and
    rudders are those of the vessel of `session` or the vessel file `vessel`, by their layout names (a rudder
    is "<thruster>_rudder"); without either, Cybership II's."""
    cat = catalog()
    if session is not None:
        rec = svc.engine.sessions.get(session)
        if rec is None:
            raise CommandError(404, f"session: unknown session {session!r}")
        scen = cat.scenarios.get(rec.scenario)
        own = scen.vessel if scen is not None else None
        if vessel is not None and vessel != own:
            raise CommandError(409, f"vessel: {vessel!r} is not the vessel of session {session} ({own!r}); "
                                    "give one of them")
        vessel = own
    units: list[tuple[str, str]] = [(t, "thruster") for t in THRUSTERS] + [(r, "rudder") for r in RUDDERS]
    if vessel is not None:
        if vessel not in cat.vessels:
            raise CommandError(404, f"vessel: unknown vessel {vessel!r} (allowed: {', '.join(cat.vessels)})")
        layout = cat.vessels[vessel].thrusters
        units = [(t.name, "thruster") for t in layout]
        units += [(f"{t.name}_rudder", "rudder") for t in layout if getattr(t, "rudder", None) is not None]
    out = [FaultEntry(target=t, kind=kind, modes=list(fault_modes_of(t) if kind == "rudder" else THRUSTER_FAULT_MODES),
                      magnitude=None if kind == "rudder" else THRUSTER_MAGNITUDE) for t, kind in units]
    for t in (t for t in FAULT_TARGETS if t in SENSOR_NAMES or t == "imu"):
        out.append(FaultEntry(target=t, kind="sensor", modes=list(fault_modes_of(t)), magnitude=MAGNITUDE.get(t)))
    return out


@router.get("/api/exercises")
async def exercises(svc: ServicesDep) -> list[ExerciseInfo]:
    """The exercises of config/exercises; a malformed file is listed with valid: false and the reason."""
    return svc.exercise_list
