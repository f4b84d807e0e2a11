"""The FastAPI app: the routers of server/routes/, the services they share, the error format, web/.

Every error is {"detail": "<field>: <message> (allowed range [lo, hi] unit)"}, a string, for refused
commands (CommandError) and for bodies FastAPI validates against their models (422) alike.
"""
from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match, Mount

from server import commands, metrics
from server.deps import Services
from server.engine import Engine
from server.errors import ERROR_RESPONSES, CommandError, responses, validation_detail
from server.guard import RequestGuard, allowed_hosts
from server.presets import PresetStore
from server.routes import ROUTERS
from server.settings import Settings
from server.tasks import spawn
from server.thesis import ThesisRuns
from server.twin_jobs import Helper
from sim.config import catalog
from sim.exercise import exercise_catalog
from sim.names import RUDDERS, THRUSTERS

log = logging.getLogger("server")
# Paths the web console's static files never answer, so a wrong method on an API route is that route's
# 405 (with its Allow header), not the static files' "GET, HEAD".
API_PREFIXES = ("/api/", "/ws/", "/metrics", "/openapi.json", "/docs", "/redoc")


class WebMount(Mount):
    def matches(self, scope):
        if scope.get("path", "").startswith(API_PREFIXES):
            return Match.NONE, {}
        return super().matches(scope)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    cat = catalog()
    for bad in cat.invalid:
        log.error("skipped invalid %s file %s", bad["kind"], bad["error"])
    if not cat.scenarios:
        raise SystemExit("error: no valid scenario file: " + "; ".join(b["error"] for b in cat.invalid))
    if settings.scenario not in cat.scenarios:
        fallback = "training" if "training" in cat.scenarios else next(iter(cat.scenarios))
        log.error("default scenario %r is invalid; using %r instead", settings.scenario, fallback)
        settings = settings.model_copy(update={"scenario": fallback})
    engine = Engine(workers=settings.workers, max_sessions=settings.max_sessions, mode=settings.worker_mode,
                    use_dp=settings.dp, log_level=settings.log_level.upper(), command_rate=settings.command_rate)
    helper = Helper()
    scenarios = [{"name": n, "description": s.description, "default": n == settings.scenario, "valid": True,
                  "kind": "scenario", "vessel": s.vessel, "vessel_name": cat.vessels[s.vessel].name}
                 for n, s in cat.scenarios.items()]
    scenarios += [{"name": b["name"], "description": "", "default": False, "valid": False, "kind": b["kind"],
                   "file": b["file"], "error": b["error"]} for b in cat.invalid]
    recorder = None
    if settings.record:
        from server.store import Recorder, database_url
        recorder = Recorder(database_url(settings.data_dir, settings.database_url))
        n = recorder.close_interrupted()
        if n:
            log.warning("recording: %d sessions of an earlier run ended without being closed (marked ended)", n)
    engine.recorder = recorder
    presets = PresetStore(settings.presets_file, settings.max_presets, db=recorder.db if recorder else None)
    svc = Services(settings=settings, engine=engine, presets=presets,
                   helper=helper, thesis=ThesisRuns(helper), scenarios=scenarios, invalid=cat.invalid)
    svc.metrics = metrics.registry(engine, lambda: svc.viewer)
    if recorder is not None:
        from server.recording import Replays
        svc.replays = Replays(recorder, engine)
    good, bad = exercise_catalog()
    for b in bad:
        log.error("skipped invalid exercise file %s", b["error"])
    svc.exercises = good
    svc.exercise_list = [{"name": n, "valid": True, "title": e.title, "description": e.description,
                          "scenario": e.scenario, "seed": e.seed, "objectives": e.objectives.model_dump(),
                          "timeline": [i.model_dump() for i in e.timeline]} for n, e in good.items()]
    svc.exercise_list += [{"name": b["name"], "valid": False, "file": b["file"], "error": b["error"]} for b in bad]

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        await engine.start()
        if svc.replays is not None and settings.worker_mode == "process":
            svc.replays.start_process()           # replay and debrief compute off this process's GIL
        svc.presets.builtin = frozenset(engine.dp_presets)
        commands.GAIN_SCHEMA.update(engine.gain_schema or {})
        if settings.viser:
            from server.viewer import HullView
            default = catalog().scenarios.get(settings.scenario)      # a view on no session shows its vessel
            svc.viewer = await asyncio.to_thread(HullView, engine, settings.host, settings.viser_port, settings.hdri,
                                                 default.vessel if default is not None else "cybership2")
        reaper = spawn(engine.run_reaper(settings.idle_timeout), name="idle-reaper")
        try:
            yield
        finally:
            reaper.cancel()
            if svc.viewer is not None:
                svc.viewer.stop()
            helper.stop()
            await engine.stop()
            if svc.replays is not None:
                svc.replays.close()
            if recorder is not None:
                await recorder.flush()
                await asyncio.to_thread(recorder.close)

    app = FastAPI(title="Cybership II DP console", version="0.1.0", lifespan=lifespan,
                  description="Sessions of the DP simulator, streamed over websockets; see docs/architecture.md.")
    app.state.services = svc
    app.add_exception_handler(CommandError, command_error)
    app.add_exception_handler(StarletteHTTPException, http_error)
    app.add_exception_handler(RequestValidationError, request_validation_error)
    app.add_middleware(RequestGuard, hosts=allowed_hosts(settings.host, settings.allow_host),
                       origins=settings.allow_origin, max_body=settings.max_body,
                       large={"/api/recordings/import": settings.max_import})
    for router in ROUTERS:
        app.include_router(router, responses=ERROR_RESPONSES)

    @app.get("/", include_in_schema=False)
    async def index():
        page = settings.web_dir / "index.html"
        if page.is_file():
            return HTMLResponse(page.read_text(encoding="utf-8"))
        return HTMLResponse("<!doctype html><title>DP console</title><p>The web console (web/index.html) is "
                            "missing. The API is up: <a href='/docs'>/docs</a>.</p>")

    plain_openapi = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            # the vessels sessions can run on: those of the valid scenarios
            used = [cat.vessels[n] for n in sorted({s.vessel for s in cat.scenarios.values()})]
            app.openapi_schema = honest_openapi(plain_openapi(), engine.gain_schema, used,
                                                list(cat.scenarios), list(svc.exercises))
        return app.openapi_schema

    app.openapi = openapi   # type: ignore[method-assign]

    if settings.web_dir.is_dir():
        app.router.routes.append(WebMount("/", StaticFiles(directory=settings.web_dir, html=True), name="web"))
    return app


def honest_openapi(spec: dict, gain_schema: dict | None = None, vessels: list | None = None,
                   scenarios: list[str] | None = None, exercises: list[str] | None = None) -> dict:
    """What FastAPI cannot see: the refusals of server/guard.py (every write may meet the Origin check and
    the body limits), the DP system's gain schema (known once a worker reported it) in the bodies that
    carry gains, the vessels' actuator limits in the actuators command, the valid scenario names, and
    references into a model's own $defs, which are moved to components/schemas."""
    writes = {"post", "put", "patch", "delete"}
    for ops in spec["paths"].values():
        for method, op in ops.items():
            if method not in writes:
                continue
            extra = (403, 413) + ((400, 415) if "requestBody" in op else ())
            for code, body in responses(*extra).items():
                op["responses"].setdefault(str(code), {"description": body["description"],
                                                       "content": {"application/json": {
                                                           "schema": {"$ref": "#/components/schemas/ErrorDetail"}}}})
    schemas = spec.setdefault("components", {}).setdefault("schemas", {})

    def lift(node):
        if isinstance(node, dict):
            for name, sub in node.pop("$defs", {}).items():
                schemas.setdefault(name, lift(sub))
            for k, v in node.items():
                if k == "$ref" and isinstance(v, str) and v.startswith("#/$defs/"):
                    node[k] = "#/components/schemas/" + v.removeprefix("#/$defs/")
                else:
                    lift(v)
        elif isinstance(node, list):
            for v in node:
                lift(v)
        return node

    lift(spec)
    from server.recording import RECORDING_FILE_SCHEMA
    schemas.setdefault("RecordingFile", RECORDING_FILE_SCHEMA)
    create = schemas.get("CreateSession", {}).get("properties", {})
    if scenarios and "scenario" in create:
        create["scenario"]["anyOf"] = [{"type": "string", "enum": scenarios}, {"type": "null"}]
    if exercises is not None and "exercise" in create:       # the valid exercises only (none: only null)
        create["exercise"]["anyOf"] = [{"type": "string", "enum": exercises}] * bool(exercises) + [{"type": "null"}]
    act = schemas.get("ActuatorsCmd", {}).get("properties", {})
    if vessels and "omega" in act:
        # per position in ω, the largest limit of any vessel with a thruster there; δ within the largest δ_max
        n = max(len(v.thrusters) for v in vessels)
        lim = [max(v.thrusters[i].omega_max for v in vessels if len(v.thrusters) > i) for i in range(n)]
        rudder = max((t.rudder.delta_max_deg for v in vessels for t in v.thrusters
                      if getattr(t, "rudder", None) is not None), default=0.0)
        act["omega"]["prefixItems"] = [{"type": "number", "minimum": -w, "maximum": w} for w in lim]
        for s in act["delta_deg"].get("anyOf", [act["delta_deg"]]):
            if s.get("type") == "array":
                s["items"] = {"type": "number", "minimum": -rudder, "maximum": rudder}
        act["omega"]["description"] += " (each within the vessel's limit: 422 beyond it)"
        # faults: every vessel's thrusters and rudders beside Cybership II's (a session takes its own: 409 else)
        units = [n for n in dict.fromkeys(t.name for v in vessels for t in v.thrusters) if n not in THRUSTERS]
        rudders = [f"{n}_rudder" for n in dict.fromkeys(t.name for v in vessels for t in v.thrusters
                                                        if getattr(t, "rudder", None) is not None)]
        for alt in schemas.get("FaultCmd", {}).get("oneOf", []):
            enum = alt.get("properties", {}).get("target", {}).get("enum")
            if enum and set(enum) & set(THRUSTERS):
                enum.extend(u for u in units if u not in enum)
            elif enum and set(enum) & set(RUDDERS):
                enum.extend(r for r in rudders if r not in enum)
    if gain_schema:
        groups = {g: {**sch, "minProperties": 1} for g, sch in gain_schema.items()}
        preset = schemas.get("Preset", {}).get("properties", {})
        if "gains" in preset:
            preset["gains"] = {"type": "object", "properties": groups, "additionalProperties": False,
                               "minProperties": 1, "description": preset["gains"].get("description", "")}
        if "GainsCmd" in schemas:
            schemas["GainsCmd"] = {
                "description": schemas["GainsCmd"].get("description", ""),
                "oneOf": [{"type": "object", "required": ["group", "values"], "additionalProperties": False,
                           "properties": {"group": {"const": g}, "values": sch}} for g, sch in groups.items()]}
    return spec


async def http_error(request: Request, err: StarletteHTTPException) -> JSONResponse:
    """Starlette's own refusals in the API's error format; a 405 lists every method of the path (its
    routes are one per method, and Starlette names only the first one's)."""
    headers = dict(err.headers or {})
    if err.status_code == 405:
        path = request.scope.get("path", "")
        methods = sorted({m for r in request.app.routes if isinstance(r, APIRoute) and r.path_regex.match(path)
                          for m in r.methods})
        headers["Allow"] = ", ".join(methods)
        return JSONResponse({"detail": f"method: {request.method} is not allowed here (allowed: "
                                       f"{', '.join(methods)})"}, status_code=405, headers=headers)
    return JSONResponse({"detail": str(err.detail)}, status_code=err.status_code, headers=headers)


async def command_error(request: Request, err: CommandError) -> JSONResponse:
    return JSONResponse({"detail": err.message}, status_code=err.status)


async def request_validation_error(request: Request, err: RequestValidationError) -> JSONResponse:
    """FastAPI's validation of a typed body or query, in the API's one error format (a string naming
    the field and its allowed range); malformed JSON is a 400."""
    errors = err.errors()
    bad_json = next((e for e in errors if e["type"] == "json_invalid"), None)
    if bad_json is not None:
        why = (bad_json.get("ctx") or {}).get("error", bad_json["msg"])
        return JSONResponse({"detail": f"body: malformed JSON ({why})"}, status_code=400)
    route = request.scope.get("route")
    model = _body_model(route)
    if model is not None and err.body is not None and not isinstance(err.body, dict):
        return JSONResponse({"detail": f"body: must be a JSON object, got {type(err.body).__name__}"}, status_code=422)
    parts = []
    if model is not None and any(e["loc"][:1] == ("body",) for e in errors):
        # Validated again to get pydantic's own error, whose fields format_validation_error can look up.
        try:
            model.model_validate(err.body if err.body is not None else {})
        except ValidationError as verr:
            parts.append(validation_detail(verr, model))
    for e in errors:
        if e["loc"][:1] != ("body",) or model is None:
            where = ".".join(str(p) for p in e["loc"][1:]) or e["loc"][0]
            parts.append(f"{where}: {e['msg']}{_param_range(route, e['loc'])}")
    return JSONResponse({"detail": "; ".join(parts) or "request: invalid"}, status_code=422)


def _body_model(route) -> type[BaseModel] | None:
    field = getattr(route, "body_field", None) if isinstance(route, APIRoute) else None
    ann = getattr(getattr(field, "field_info", None), "annotation", None)
    return ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None


def _param_range(route, loc: tuple) -> str:
    """" (allowed range [lo, hi] unit)" of a query or path parameter with ge/le bounds."""
    if not isinstance(route, APIRoute) or len(loc) != 2:
        return ""
    params = route.dependant.query_params + route.dependant.path_params
    for dep in route.dependant.dependencies:
        params += dep.query_params + dep.path_params
    info = next((p.field_info for p in params if p.alias == loc[1]), None)
    if info is None:
        return ""
    lo = next((m.ge for m in info.metadata if hasattr(m, "ge")), None)
    hi = next((m.le for m in info.metadata if hasattr(m, "le")), None)
    if lo is None or hi is None:
        return ""
    unit = (info.json_schema_extra or {}).get("unit", "") if isinstance(info.json_schema_extra, dict) else ""
    return f" (allowed range [{lo:g}, {hi:g}]{' ' + unit if unit else ''})"
