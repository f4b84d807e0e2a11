"""The server itself: readiness, the vessel drawn by the console, the 3D view's address, metrics."""
from __future__ import annotations

import math
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field

from server.deps import ServicesDep
from server.errors import CommandError, ErrorDetail, responses
from server.metrics import render
from sim.config import catalog

router = APIRouter(tags=["server"])


class WorkerHealth(BaseModel):
    index: int
    pid: int | None
    alive: bool
    ready: bool
    sessions: int = Field(description="sessions this process assigned to it")
    worker_sessions: int | None = Field(description="sessions the worker itself reported last (stats, 1 s)")
    heard_s: float = Field(description="seconds since its last heartbeat")


class Health(BaseModel):
    ok: bool
    status: str = Field(description="ok, or degraded while a failed session worker is replaced")
    degraded: list[str] = Field(description="what is wrong, while it lasts")
    workers: int = Field(description="session workers running")
    sessions: int
    dp: bool = Field(description="the DP system is part of this build")
    worker_detail: list[WorkerHealth]
    invalid_config: list[str] = Field(description="configuration files skipped at start (GET /api/scenarios)")
    recording: str = Field("off", description="the recording database: off, sqlite, postgresql ...")
    recording_error: str | None = Field(None, description="a recording write failed within the last minute "
                                                          "(the sessions go on; not recorded meanwhile)")


class Hull(BaseModel):
    length: float = Field(description="length over all [m]")
    beam: float = Field(description="[m]")
    draft: float = Field(description="[m]")


class Actuator(BaseModel):
    name: str
    type: str = Field(description="tunnel, propeller (a main propeller, with or without a rudder) or azimuth")
    kind: str = Field(description="main (a propeller), tunnel or azimuth: what the console draws")
    x: float = Field(description="position in the body frame, forward of midships [m]")
    y: float = Field(description="position in the body frame, to starboard [m]")
    omega_max: float = Field(description="shaft-speed limit [rev/s]")
    thrust_max: float = Field(description="thrust ahead at omega_max, k_Tp ω_max² [N]")
    power_max: float = Field(description="shaft power at omega_max, 2π K_Q ρ d⁵ ω_max³ [W]")
    rudder: bool
    direction_deg: float | None = Field(None, description="a tunnel's direction of positive thrust in b [deg]")
    slew_rate_deg: float | None = Field(None, description="an azimuth's slew-rate limit [deg/s]")
    forbidden_zones_deg: list[tuple[float, float]] = Field(
        default_factory=list, description="an azimuth's forbidden thrust-direction sectors [from, to] [deg]")


class Rudder(BaseModel):
    delta_max_deg: float = Field(description="rudder-angle limit [deg]")
    rate_max_deg: float = Field(description="rudder rate limit [deg/s], 0 = none")


class VesselLayout(BaseModel):
    name: str
    scale: float = Field(description="Froude scale factor λ of the model (1: full scale)")
    hull: Hull
    actuators: list[Actuator] = Field(description="the thrusters, in the vessel file's order (the order of ω)")
    rudder: Rudder | None = Field(description="the limits of the first rudder (none: the vessel has no rudder)")


def layout(v) -> VesselLayout:
    """The console's view of a vessel file's hull and [[thrusters]]."""
    units, rudders = [], []
    for t in v.thrusters:
        rudder = getattr(t, "rudder", None)
        if rudder is not None:
            rudders.append(rudder)
        units.append(Actuator(
            name=t.name, type=t.type, kind="main" if t.type == "propeller" else t.type,
            x=t.position[0], y=t.position[1], omega_max=t.omega_max, thrust_max=t.k_tp * t.omega_max ** 2,
            power_max=2.0 * math.pi * t.k_q * v.rho * t.diameter ** 5 * t.omega_max ** 3, rudder=rudder is not None,
            direction_deg=getattr(t, "direction_deg", None), slew_rate_deg=getattr(t, "slew_rate_deg", None),
            forbidden_zones_deg=list(getattr(t, "forbidden_zones_deg", ()))))
    r = rudders[0] if rudders else None
    return VesselLayout(name=v.name, scale=v.scale, hull=Hull(**v.hull.model_dump()), actuators=units,
                        rudder=Rudder(delta_max_deg=r.delta_max_deg, rate_max_deg=r.rate_max_deg) if r else None)


class ViserInfo(BaseModel):
    port: int
    url: str
    session: str | None = Field(description="the session a 3D view on no session follows (the one opened last)")
    clients: int
    views: dict[str, str | None] = Field({}, description="{viser client id: the session it shows}; a console "
                                                         "names its session with ?websocket=ws://HOST:PORT/s/<id>")
    poses: dict[str, list[float] | None] = Field({}, description="{viser client id: the pose [N, E, ψ] its scene "
                                                                 "shows now (m, m, rad)}")


@router.get("/api/health", responses={503: {"model": Health, "description": "a session worker is down or "
                                                                          "being replaced"}})
async def health(svc: ServicesDep) -> Health:
    """Readiness: every session worker is running and beating (503 with the reason while one is replaced)."""
    engine = svc.engine
    h = engine.health
    alive = sum(1 for w in h["workers"] if w["alive"])
    body = Health(ok=h["ok"], status="ok" if h["ok"] else "degraded", degraded=h["degraded"], workers=alive,
                  sessions=len(engine.sessions), dp=engine.dp_available, worker_detail=h["workers"],
                  invalid_config=[b["error"] for b in svc.invalid],
                  recording=engine.recorder.kind if engine.recorder is not None else "off",
                  recording_error=engine.recorder.health if engine.recorder is not None else None)
    if not body.ok:
        return JSONResponse(body.model_dump(), status_code=503)
    return body


@router.get("/api/vessel", responses=responses(404, 422))
async def vessel(svc: ServicesDep, scenario: Annotated[str | None, Query(max_length=200)] = None,
                 name: Annotated[str | None, Query(max_length=200)] = None) -> VesselLayout:
    """Geometry and thruster layout of a vessel, from its config/vessels/*.toml: what the console draws. The
    vessel is `name`, or the vessel of `scenario`, or that of the server's default scenario."""
    cat = catalog()
    if name is not None:
        if name not in cat.vessels:
            raise CommandError(404, f"name: unknown vessel {name!r} (allowed: {', '.join(cat.vessels)})")
        return layout(cat.vessels[name])
    scen = scenario or svc.settings.scenario
    if scen not in cat.scenarios:
        raise CommandError(404, f"scenario: unknown scenario {scen!r} (allowed: {', '.join(cat.scenarios)})")
    return layout(cat.vessels[cat.scenarios[scen].vessel])


@router.get("/api/viser", responses={404: {"model": ErrorDetail, "description": "the 3D view is off (--no-viser)"}})
async def viser_info(request: Request, svc: ServicesDep) -> ViserInfo:
    """Where the 3D view (a viser server on its own port) is, and the session it follows."""
    v = svc.viewer
    if v is None:
        raise CommandError(404, "3D view: not running (the server was started with --no-viser)")
    host = request.url.hostname or svc.settings.host
    return ViserInfo(port=v.port, url=f"http://{host}:{v.port}/", session=svc.engine.viewer_session,
                     clients=v.client_count(), views={str(k): s for k, s in v.client_sessions().items()},
                     poses={str(k): list(p) if p else None for k, p in v.client_poses().items()})


@router.get("/metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}})
async def metrics(svc: ServicesDep) -> Response:
    """Prometheus text exposition format."""
    body, media = render(svc.metrics)
    return Response(body, media_type=media)
