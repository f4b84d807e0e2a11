"""The instructor's routes: who they are, the exercises to start, the fault catalogue
(docs/architecture.md "Instructor"). Taking control, messages and scheduled faults are commands
(server/routes/commands.py)."""
from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, Field

from server.commands import FAULT_MODES_OF
from server.deps import Instructor, ServicesDep
from server.errors import responses
from sim.names import RUDDERS, THRUSTERS

router = APIRouter(tags=["instructor"])

# What the magnitude of a sensor fault means (sim/plant/sensors.py), per target.
MAGNITUDE = {"position": "jump: offset north [m]; drift: rate [m/s]; noisy: noise × factor",
             "heading": "jump: offset [deg]; drift: rate [deg/s]; noisy: noise × factor",
             "imu": "jump/drift: accelerometer offset [m/s²] / rate; noisy: noise × factor",
             "wind": "jump/drift: speed offset [m/s] / rate; noisy: noise × factor"}
MAGNITUDE |= {f"{base}{k}": MAGNITUDE[base] for base in ("position", "heading") for k in (2, 3)}
MAGNITUDE["wind2"] = MAGNITUDE["wind"]
MAGNITUDE |= {t: "loss: share of thrust lost, in (0, 1]; runaway: < 0 astern" for t in THRUSTERS}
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


@router.get("/api/faults")
async def faults() -> list[FaultEntry]:
    """The fault catalogue: every target the simulation can fail and its modes (sim.names)."""
    out = []
    for targets, modes in FAULT_MODES_OF.items():
        for t in targets:
            kind = "thruster" if t in THRUSTERS else "rudder" if t in RUDDERS else "sensor"
            out.append(FaultEntry(target=t, kind=kind, modes=list(modes), magnitude=MAGNITUDE.get(t)))
    order = {"thruster": 0, "rudder": 1, "sensor": 2}
    return sorted(out, key=lambda f: order[f.kind])


@router.get("/api/exercises")
async def exercises(svc: ServicesDep) -> list[ExerciseInfo]:
    """The exercises of config/exercises; a malformed file is listed with valid: false and the reason."""
    return svc.exercise_list
