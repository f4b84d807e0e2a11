"""The server itself: readiness, the vessel drawn by the console, the 3D view's address, metrics."""
from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field

from server.deps import EngineDep, ServicesDep
from server.errors import CommandError
from server.metrics import render
from sim.config import ConfigError, load_scenario, load_vessel, scenario_names

router = APIRouter(tags=["server"])


class Health(BaseModel):
    ok: bool
    workers: int = Field(description="session workers running")
    sessions: int
    dp: bool = Field(description="the DP system is part of this build")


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
    session: str | None = Field(description="the session the 3D view follows")
    clients: int


@router.get("/api/health", responses={503: {"model": Health, "description": "a session worker is down"}})
async def health(engine: EngineDep) -> Health:
    """Readiness: every session worker is running."""
    alive = sum(1 for w in engine.workers if w.alive)
    body = Health(ok=alive == len(engine.workers) and alive > 0, workers=alive, sessions=len(engine.sessions),
                  dp=engine.dp_available)
    if not body.ok:
        return JSONResponse(body.model_dump(), status_code=503)
    return body


@router.get("/api/vessel")
async def vessel(svc: ServicesDep, scenario: str | None = None) -> VesselLayout:
    """Geometry and thruster layout of the vessel of a scenario (the server's default scenario when
    omitted), from its config/vessels/*.toml: what the console draws."""
    name = scenario or svc.settings.scenario
    if name not in scenario_names():
        raise CommandError(404, f"scenario: unknown scenario {name!r} (allowed: {', '.join(scenario_names())})")
    try:
        v = load_vessel(load_scenario(name).vessel)
    except ConfigError as err:
        raise CommandError(500, str(err)) from None
    a = v.actuators
    mains = [Actuator(name=n, kind="main", x=xy[0], y=xy[1], omega_max=a.main.omega_max,
                      thrust_max=a.main.k_tp * a.main.omega_max ** 2, rudder=True)
             for n, xy in (("port", a.port_xy), ("starboard", a.starboard_xy))]
    bow = Actuator(name="bow", kind="tunnel", x=a.bow_x, y=0.0, omega_max=a.bow.omega_max,
                   thrust_max=a.bow.k_tp * a.bow.omega_max ** 2, rudder=False)
    return VesselLayout(name=v.name, scale=v.scale, hull=Hull(**v.hull.model_dump()), actuators=[*mains, bow],
                        rudder=Rudder(delta_max_deg=a.rudder.delta_max_deg, rate_max_deg=a.rudder.rate_max_deg))


@router.get("/api/viser", responses={503: {"description": "the 3D view is off (--no-viser)"}})
async def viser_info(request: Request, svc: ServicesDep) -> ViserInfo:
    """Where the 3D view (a viser server on its own port) is, and the session it follows."""
    v = svc.viewer
    if v is None:
        raise CommandError(503, "3D view: not running (the server was started with --no-viser)")
    host = request.url.hostname or svc.settings.host
    return ViserInfo(port=v.port, url=f"http://{host}:{v.port}/", session=svc.engine.viewer_session,
                     clients=v.client_count())


@router.get("/metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}})
async def metrics(svc: ServicesDep) -> Response:
    """Prometheus text exposition format."""
    body, media = render(svc.metrics)
    return Response(body, media_type=media)
