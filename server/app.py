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

from server import metrics
from server.deps import Services
from server.engine import Engine
from server.errors import ERROR_RESPONSES, CommandError, validation_detail
from server.presets import PresetStore
from server.routes import ROUTERS
from server.settings import Settings
from server.tasks import spawn
from server.thesis import ThesisRuns
from server.twin_jobs import Helper
from sim.config import load_scenario, scenario_names

log = logging.getLogger("server")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    engine = Engine(workers=settings.workers, max_sessions=settings.max_sessions, mode=settings.worker_mode,
                    use_dp=settings.dp, log_level=settings.log_level.upper())
    helper = Helper()
    svc = Services(settings=settings, engine=engine, presets=PresetStore(settings.presets_file), helper=helper,
                   thesis=ThesisRuns(helper),
                   scenarios=[{"name": n, "description": load_scenario(n).description,
                               "default": n == settings.scenario} for n in scenario_names()])
    svc.metrics = metrics.registry(engine, lambda: svc.viewer)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        await engine.start()
        if settings.viser:
            from server.viewer import HullView
            svc.viewer = await asyncio.to_thread(HullView, engine, settings.host, settings.viser_port, settings.hdri)
        reaper = spawn(engine.run_reaper(settings.idle_timeout), name="idle-reaper")
        try:
            yield
        finally:
            reaper.cancel()
            if svc.viewer is not None:
                svc.viewer.stop()
            helper.stop()
            await engine.stop()

    app = FastAPI(title="Cybership II DP console", version="0.1.0", lifespan=lifespan,
                  description="Sessions of the DP simulator, streamed over websockets; see docs/architecture.md.")
    app.state.services = svc
    app.add_exception_handler(CommandError, command_error)
    app.add_exception_handler(RequestValidationError, request_validation_error)
    for router in ROUTERS:
        app.include_router(router, responses=ERROR_RESPONSES)

    @app.get("/", include_in_schema=False)
    async def index():
        page = settings.web_dir / "index.html"
        if page.is_file():
            return HTMLResponse(page.read_text(encoding="utf-8"))
        return HTMLResponse("<!doctype html><title>DP console</title><p>The web console (web/index.html) is "
                            "missing. The API is up: <a href='/docs'>/docs</a>.</p>")

    if settings.web_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.web_dir, html=True), name="web")
    return app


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
