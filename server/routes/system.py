"""The server itself: readiness, the vessel drawn by the console, the 3D view's address, metrics."""
from __future__ import annotations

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
    kind: str = Field(description="main (stern propeller with a rudder) or tunnel (bow thruster)")
    x: float = Field(description="position in the body frame, forward of midships [m]")
    y: float = Field(description="position in the body frame, to starboard [m]")
    omega_max: float = Field(description="shaft-speed limit [rev/s]")
    thrust_max: float = Field(description="thrust ahead at omega_max, k_Tp ω_max² [N]")
    rudder: bool


class Rudder(BaseModel):
    delta_max_deg: float = Field(description="rudder-angle limit [deg]")
    rate_max_deg: float = Field(description="rudder rate limit [deg/s], 0 = none")


class VesselLayout(BaseModel):
    name: str
    scale: float = Field(description="Froude scale factor λ of the model")
    hull: Hull
    actuators: list[Actuator]
    rudder: Rudder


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
async def vessel(svc: ServicesDep, scenario: Annotated[str | None, Query(max_length=200)] = None) -> VesselLayout:
    """Geometry and thruster layout of the vessel of a scenario (the server's default scenario when
    omitted), from its config/vessels/*.toml: what the console draws."""
    name = scenario or svc.settings.scenario
    cat = catalog()
    if name not in cat.scenarios:
        raise CommandError(404, f"scenario: unknown scenario {name!r} (allowed: {', '.join(cat.scenarios)})")
    v = cat.vessels[cat.scenarios[name].vessel]
    a = v.actuators
    mains = [Actuator(name=n, kind="main", x=xy[0], y=xy[1], omega_max=a.main.omega_max,
                      thrust_max=a.main.k_tp * a.main.omega_max ** 2, rudder=True)
             for n, xy in (("port", a.port_xy), ("starboard", a.starboard_xy))]
    bow = Actuator(name="bow", kind="tunnel", x=a.bow_x, y=0.0, omega_max=a.bow.omega_max,
                   thrust_max=a.bow.k_tp * a.bow.omega_max ** 2, rudder=False)
    return VesselLayout(name=v.name, scale=v.scale, hull=Hull(**v.hull.model_dump()), actuators=[*mains, bow],
                        rudder=Rudder(delta_max_deg=a.rudder.delta_max_deg, rate_max_deg=a.rudder.rate_max_deg))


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
