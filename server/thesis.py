"""The thesis' Ch. 7 sway step as a background job of the web process (POST /api/thesis-run).

One job runs at a time in the helper process (server/twin_jobs.py); a second identical request joins
the running job, a different one is refused (409). The job task is kept by server.tasks.spawn, and
however it ends (an answer, an error, the helper dying, a timeout, cancellation) the job leaves
"running", so a later request is never refused for ever.
"""
from __future__ import annotations

import asyncio
import logging
import secrets
import time
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

from server.commands import Int
from server.errors import CommandError
from server.tasks import spawn
from sim.config import F

log = logging.getLogger("server.thesis")
MAX_JOBS_KEPT = 4


class ThesisRunRequest(BaseModel):
    """The arguments of `python -m sim.experiments.rudder_step` (its defaults when omitted)."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)
    seed: Int = F(1, 0, 2**31 - 1, "", "seed of the sensor noise")
    duration: float = F(60.0, 4.0, 120.0, "s", "length of each run")
    alpha_max: list[Annotated[float, Field(ge=0.0, le=45.0)]] = Field(
        [0.0, 10.0, 20.0, 32.0], min_length=1, max_length=6, json_schema_extra={"unit": "deg"},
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
    def __init__(self, helper):
        self.helper = helper                 # server.twin_jobs.Helper (or a stand-in in tests)
        self.jobs: dict[str, Job] = {}

    def start(self, params: dict) -> Job:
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
        spawn(self._run(job), name=f"thesis-run-{job.id}")
        return job

    async def _run(self, job: Job) -> None:
        def progress(f: float) -> None:
            job.progress = min(max(f, job.progress), 1.0)
        try:
            job.payload = await self.helper.call("thesis", job.params, progress)
            job.status, job.progress = "done", 1.0
        except CommandError as err:          # the job failed, the helper died or did not answer in time
            job.status, job.error = "error", err.message
        except asyncio.CancelledError:       # shutdown
            job.status, job.error = "error", "cancelled (the server is stopping)"
            raise
        except Exception as err:             # never leaves a job "running" for ever
            job.status, job.error = "error", f"{type(err).__name__}: {err}"
        finally:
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
