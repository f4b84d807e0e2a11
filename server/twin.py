"""Twin (A/B) sessions and the thesis run in the server (issue 7); see docs/architecture.md "Server API".

A twin is one session (one real-time clock, one event log) whose simulation is a sim.twin.TwinSimulation:
    POST /api/sessions {"scenario", "seed", "twin": {"a": {"allocation": "pinv"},
                                                    "b": {"allocation": "rudder", "alpha_max_deg": 32}}}
Its commands go through the same server.session.apply_command as any session's, to both runs. Its
state frames carry run A at the top level, run B under "b" and the comparison under "twin".

Routes added here (`router(engine)`):
    GET  /api/sessions/{id}/twin.csv?every=0.1     the comparison's time series (CSV)
    GET  /api/sessions/{id}/twin.png               its plot (PNG)
    POST /api/thesis-run {seed?, duration?, alpha_max?} → 202 {id, status, progress, ...}
    GET  /api/thesis-run/{job}                     status, progress, and when done the result
    GET  /api/thesis-run/{job}/result.json | plot.png | data.csv
The thesis run and the exports' formatting run in the helper process of server/twin_jobs.py.
"""
from __future__ import annotations

import json
import logging
import secrets
import time
from typing import Annotated

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from server.commands import CommandError
from server.twin_jobs import Helper, JobError
from sim.config import F, format_validation_error

log = logging.getLogger("server.twin")
MAX_JOBS_KEPT = 4


# ---------------------------------------------------------------------- in the worker
def new_twin(scenario: str, seed: int, twin: dict, use_dp: bool = True):
    """(TwinSimulation, its TwinDP, "") for server.session.Session; the twin needs the DP system."""
    from server.session import load_dp_class
    from sim.twin import TwinSimulation, parse_twin
    if not use_dp:
        raise CommandError(503, "twin: needs the DP system, which is switched off on this server (--no-dp)")
    cls, reason = load_dp_class()
    if cls is None:
        raise CommandError(503, f"twin: needs the DP system: {reason}")
    try:
        cfg = parse_twin(twin)
    except ValueError as err:
        raise CommandError(422, str(err)) from None
    sim = TwinSimulation(scenario, seed, cfg.a, cfg.b, dp_class=cls)
    return sim, sim.dp, ""


def twin_log(session, every_s: float) -> dict:
    """The twin's log rows about every `every_s` seconds (raw numbers: formatting is the helper's)."""
    sim = session.sim
    if not hasattr(sim, "log"):
        raise CommandError(409, f"twin: session {session.id} is not a twin session (start one with \"twin\")")
    every = max(1, int(round(every_s / (sim.dt * sim.log.stride)))) if every_s > 0 else 1
    return {"data": sim.log.array(every), "froude": sim.froude, "runs": sim.run_config(), "t": sim.t,
            "scenario": sim.scenario.name, "seed": sim.seed}


# ---------------------------------------------------------------------- thesis run jobs
class ThesisRunRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    seed: int = F(1, 0, 2**31 - 1, "", "seed of the sensor noise")
    duration: float = F(60.0, 4.0, 120.0, "s", "length of each run")
    alpha_max: list[Annotated[float, Field(ge=0.0, le=45.0)]] = Field(
        [0.0, 10.0, 20.0, 32.0], min_length=1, max_length=6,
        description="α_max per run [deg], each in [0, 45]; the ratios need 0 among them")


class Job:
    def __init__(self, params: dict):
        self.id = secrets.token_hex(4)
        self.params = params
        self.status = "running"
        self.progress = 0.0
        self.started = time.monotonic()
        self.started_wall = time.time()
        self.finished: float | None = None
        self.error: str | None = None
        self.payload: dict | None = None

    def info(self, full: bool = True) -> dict:
        end = self.finished if self.finished is not None else time.monotonic()
        out = {"id": self.id, "status": self.status, "progress": self.progress, "params": self.params,
               "elapsed_s": end - self.started, "error": self.error,
               "command": "python -m sim.experiments.rudder_step --alpha-max "
                          + " ".join(f"{a:g}" for a in self.params["alpha_max"])
                          + f" --seed {self.params['seed']} --duration {self.params['duration']:g}",
               "links": {k: f"/api/thesis-run/{self.id}/{k}" for k in ("result.json", "plot.png", "data.csv")}}
        if full and self.payload is not None:
            p = self.payload
            out.update(result=p["result"], table=p["table"], ref_sim=p["ref_sim"], ratio_keys=p["ratio_keys"])
        return out


class ThesisRuns:
    def __init__(self, helper: Helper):
        self.helper = helper
        self.jobs: dict[str, Job] = {}

    def start(self, params: dict) -> Job:
        import asyncio
        for job in self.jobs.values():
            if job.status == "running":
                if job.params == params:
                    return job      # the same run is on its way: a second click joins it
                raise CommandError(409, f"thesis run: job {job.id} is running ({job.progress:.0%}); "
                                        "one at a time on this machine")
        job = Job(params)
        self.jobs[job.id] = job
        for old in [j for j in self.jobs.values() if j.status != "running"][:-MAX_JOBS_KEPT]:
            self.jobs.pop(old.id, None)
        asyncio.get_running_loop().create_task(self._run(job))
        return job

    async def _run(self, job: Job) -> None:
        def progress(f: float) -> None:
            job.progress = min(max(f, job.progress), 1.0)
        try:
            job.payload = await self.helper.call("thesis", job.params, progress)
            job.status, job.progress = "done", 1.0
        except JobError as err:
            job.status, job.error = "error", str(err)
        except Exception as err:      # never leaves a job "running" for ever
            job.status, job.error = "error", f"{type(err).__name__}: {err}"
        job.finished = time.monotonic()
        log.info("thesis run %s: %s in %.1f s", job.id, job.status, job.finished - job.started)

    def get(self, jid: str) -> Job:
        job = self.jobs.get(jid)
        if job is None:
            raise CommandError(404, f"job: no thesis run {jid!r}")
        return job

    def done(self, jid: str) -> Job:
        job = self.get(jid)
        if job.status != "done":
            raise CommandError(409, f"job: thesis run {jid} is {job.status}"
                                    + (f": {job.error}" if job.error else f" ({job.progress:.0%})"))
        return job


# ---------------------------------------------------------------------- routes
def _download(body: bytes | str, media: str, name: str) -> Response:
    return Response(body, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"',
                                                      "Cache-Control": "no-store"})


def router(engine, helper: Helper | None = None) -> tuple[APIRouter, Helper]:
    helper = helper or Helper()
    runs = ThesisRuns(helper)
    api = APIRouter(tags=["twin"])

    async def log_of(sid: str, every: float) -> dict:
        rec = engine.get(sid)
        if not (every == every and 0.0 <= every <= 60.0):
            raise CommandError(422, f"every: {every:g} s is outside the allowed range [0, 60] s (0 = every step)")
        return await engine.request(rec.worker, "twin_log", sid=sid, every_s=every)

    def stem(out: dict, sid: str) -> str:
        return f"twin-{out['scenario']}-seed{out['seed']}-{sid}-t{out['t']:.0f}s"

    @api.get("/api/sessions/{sid}/twin.csv", summary="the twin's comparison as CSV")
    async def twin_csv(sid: str, every: float = 0.1):
        out = await log_of(sid, every)
        text = await helper.call("twin_csv", {"data": out["data"], "froude": out["froude"]})
        return _download(text, "text/csv; charset=utf-8", stem(out, sid) + ".csv")

    @api.get("/api/sessions/{sid}/twin.png", summary="the twin's comparison as a PNG plot")
    async def twin_png(sid: str):
        out = await log_of(sid, 0.1)
        png = await helper.call("twin_png", {"data": out["data"], "froude": out["froude"], "runs": out["runs"]})
        return _download(png, "image/png", stem(out, sid) + ".png")

    @api.post("/api/thesis-run", status_code=202, summary="run the thesis' Ch. 7 sway step in the background")
    async def thesis_start(request: Request):
        raw = await request.body()
        try:
            data = json.loads(raw) if raw.strip() else {}
        except (ValueError, UnicodeDecodeError) as err:
            raise CommandError(400, f"body: malformed JSON ({err})") from None
        try:
            req = ThesisRunRequest.model_validate(data)
        except ValidationError as err:
            msg = format_validation_error(err, ThesisRunRequest)
            if "alpha_max." in msg and "allowed range" not in msg:
                msg += " (allowed range [0, 45] deg)"
            raise CommandError(422, msg) from None
        job = runs.start(req.model_dump())
        return JSONResponse(job.info(full=False), status_code=202)

    @api.get("/api/thesis-run/{jid}", summary="a thesis run's status, progress and result")
    async def thesis_get(jid: str):
        return runs.get(jid).info()

    @api.get("/api/thesis-run/{jid}/result.json")
    async def thesis_json(jid: str):
        job = runs.done(jid)
        return JSONResponse(job.payload["result"])

    @api.get("/api/thesis-run/{jid}/plot.png")
    async def thesis_png(jid: str):
        job = runs.done(jid)
        return _download(job.payload["png"], "image/png", f"rudder_step-{jid}.png")

    @api.get("/api/thesis-run/{jid}/data.csv")
    async def thesis_data(jid: str):
        job = runs.done(jid)
        return _download(job.payload["csv"], "text/csv; charset=utf-8", f"rudder_step-{jid}.csv")

    return api, helper

