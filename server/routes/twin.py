"""The A/B twin's exports and the thesis run (docs/architecture.md "A/B twin sessions and the thesis run"):

    GET  /api/sessions/{sid}/twin.csv?every=0.1     the comparison's time series (CSV)
    GET  /api/sessions/{sid}/twin.png               its plot (PNG)
    POST /api/thesis-run {seed?, duration?, alpha_max?} → 202 {id, status, progress, ...}
    GET  /api/thesis-run/{job}                      status, progress, and when done the result
    GET  /api/thesis-run/{job}/result.json | plot.png | data.csv

The worker copies the twin's log rows out (server/twin.py); the formatting, plotting and the thesis run
happen in the job helper process (server/twin_jobs.py), never in the event loop.
"""
from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Query
from fastapi.responses import Response
from pydantic import BaseModel

from server.deps import Services, ServicesDep, SessionDep
from server.engine import SessionRecord
from server.errors import responses
from server.thesis import ThesisRunRequest

router = APIRouter(tags=["twin"])
CSV = {200: {"content": {"text/csv": {"schema": {"type": "string"}}}}}
PNG = {200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}}}
Every = Annotated[float, Query(ge=0.0, le=60.0, allow_inf_nan=False, json_schema_extra={"unit": "s"},
                               description="seconds between rows (0 = every physics step)")]


class JobInfo(BaseModel):
    id: str
    status: str
    progress: float
    params: dict[str, Any]
    elapsed_s: float
    error: str | None = None
    command: str
    links: dict[str, str]
    result: dict[str, Any] | None = None
    table: str | None = None
    ref_sim: dict[str, Any] | None = None
    ratio_keys: list[str] | None = None


def _download(body: bytes | str, media: str, name: str) -> Response:
    return Response(body, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"',
                                                      "Cache-Control": "no-store"})


async def _log(svc: Services, rec: SessionRecord, every: float) -> dict:
    return await svc.engine.session_request(rec, "twin_log", every_s=every)


def _stem(out: dict, sid: str) -> str:
    return f"twin-{out['scenario']}-seed{out['seed']}-{sid}-t{out['t']:.0f}s"


@router.get("/api/sessions/{sid}/twin.csv", response_class=Response, responses={**CSV, **responses(404, 409, 503, 504)})
async def twin_csv(rec: SessionDep, svc: ServicesDep, every: Every = 0.1):
    """The twin's comparison as CSV (409 for a single-run session)."""
    out = await _log(svc, rec, every)
    text = await svc.helper.call("twin_csv", {"data": out["data"], "froude": out["froude"],
                                              "thrusters": out["thrusters"]})
    return _download(text, "text/csv; charset=utf-8", _stem(out, rec.id) + ".csv")


@router.get("/api/sessions/{sid}/twin.png", response_class=Response, responses={**PNG, **responses(404, 409, 503, 504)})
async def twin_png(rec: SessionDep, svc: ServicesDep):
    """The twin's comparison plotted."""
    out = await _log(svc, rec, 0.1)
    png = await svc.helper.call("twin_png", {"data": out["data"], "froude": out["froude"], "runs": out["runs"],
                                             "thrusters": out["thrusters"], "mains": out["mains"]})
    return _download(png, "image/png", _stem(out, rec.id) + ".png")


@router.post("/api/thesis-run", status_code=202, responses=responses(409, 503))
async def thesis_start(body: Annotated[ThesisRunRequest, Body(default_factory=ThesisRunRequest)],
                       svc: ServicesDep) -> JobInfo:
    """Run the thesis' Ch. 7 sway step in the background; the same request while it runs joins it,
    another one is refused (409)."""
    return svc.thesis.start(body.model_dump()).info(full=False)


@router.get("/api/thesis-run/{jid}", responses=responses(404))
async def thesis_get(jid: str, svc: ServicesDep) -> JobInfo:
    """A thesis run's status, progress and, when done, its result."""
    return svc.thesis.get(jid).info()


@router.get("/api/thesis-run/{jid}/result.json", responses=responses(404, 409))
async def thesis_json(jid: str, svc: ServicesDep) -> dict[str, Any]:
    """The CLI's JSON (409 until done)."""
    return svc.thesis.done(jid).payload["result"]


@router.get("/api/thesis-run/{jid}/plot.png", response_class=Response, responses={**PNG, **responses(404, 409)})
async def thesis_png(jid: str, svc: ServicesDep):
    return _download(svc.thesis.done(jid).payload["png"], "image/png", f"rudder_step-{jid}.png")


@router.get("/api/thesis-run/{jid}/data.csv", response_class=Response, responses={**CSV, **responses(404, 409)})
async def thesis_data(jid: str, svc: ServicesDep):
    return _download(svc.thesis.done(jid).payload["csv"], "text/csv; charset=utf-8", f"rudder_step-{jid}.csv")
