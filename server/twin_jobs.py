"""Background jobs of the A/B view (issue 7) in one helper process: the thesis' Ch. 7 run and the
CSV/PNG exports.

The web process's event loop only moves bytes and the session workers keep their real-time clocks,
so anything that takes CPU for more than a few milliseconds runs here: a spawned process (never
fork a process that already runs threads), started on first use, niced so the real-time sessions
win the cores, talking over one Pipe. Jobs run one at a time, in order.

Messages in:  (op, job_id, args)          op ∈ thesis, twin_csv, twin_png, stop
Messages out: ("progress", job_id, fraction) · ("done", job_id, payload) · ("error", job_id, message)
"""
from __future__ import annotations

import asyncio
import io
import logging
import multiprocessing as mp
import os
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable

log = logging.getLogger("server.twin_jobs")
NICE = 10


# ---------------------------------------------------------------------- in the helper process
def thesis_job(args: dict, progress: Callable[[float], None]) -> dict:
    """The Ch. 7 sway step exactly as `python -m sim.experiments.rudder_step` runs it (same function,
    same arguments), plus its plot (the CLI's --plot) and the time series as CSV."""
    import numpy as np

    from sim.experiments import rudder_step as rs
    alphas = [float(a) for a in args["alpha_max"]]
    runs, result = rs.experiment(alphas, int(args["seed"]), float(args["duration"]), progress=progress)
    with tempfile.TemporaryDirectory(prefix="thesis-run-") as tmp:
        png = Path(tmp) / "rudder_step.png"
        rs.plot(runs, np.array(list(result["setup"]["omega_ref_rev_s"].values())), png)
        png_bytes = png.read_bytes()
    ratios = {float(k): v for k, v in result["ratios_to_alpha0"].items()}
    return {"result": result, "png": png_bytes, "csv": thesis_csv(runs, result),
            "table": rs.table(result["runs"], ratios) if ratios else "",
            "ref_sim": {f"{k:g}": dict(zip(rs.RATIO_KEYS, v)) for k, v in rs.REF_SIM.items()},
            "ratio_keys": list(rs.RATIO_KEYS)}


def thesis_csv(runs, result) -> str:
    """Per α_max: shaft speeds, rudder angles, normalised power P̄ = (|ω|/ω_ref)³ and its running
    integral (allocation.md §4, ω_ref as in the JSON), position; one row per physics step."""
    import numpy as np

    from sim.allocation.power import normalised_power
    ref = np.array(list(result["setup"]["omega_ref_rev_s"].values()))
    t = runs[0].t
    names, cols = ["t_s"], [t]
    for r in runs:
        tag = f"a{r.alpha_max_deg:g}"
        p = normalised_power(r.omega, ref)
        e = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(r.t)[:, None], axis=0)])
        names += [f"{tag}_omega_port_rev_s", f"{tag}_omega_starboard_rev_s", f"{tag}_omega_bow_rev_s",
                  f"{tag}_delta_port_deg", f"{tag}_delta_starboard_deg",
                  f"{tag}_power_norm_port", f"{tag}_power_norm_starboard", f"{tag}_power_norm_bow",
                  f"{tag}_energy_norm_mains_s", f"{tag}_energy_norm_bow_s", f"{tag}_east_m", f"{tag}_tau_y_cmd_N"]
        cols += [r.omega[:, 0], r.omega[:, 1], r.omega[:, 2], np.degrees(r.delta[:, 0]), np.degrees(r.delta[:, 1]),
                 p[:, 0], p[:, 1], p[:, 2], e[:, 0] + e[:, 1], e[:, 2], r.eta[:, 1], r.tau_cmd[:, 1]]
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, np.column_stack(cols), delimiter=",", fmt="%.9g")
    return buf.getvalue()


def twin_csv_job(args: dict, progress) -> str:
    from sim.twin import log_csv
    return log_csv(args["data"], args["froude"])


def twin_png_job(args: dict, progress) -> bytes:
    from sim.twin import log_plot_png
    return log_plot_png(args["data"], args["froude"], args["runs"])


OPS = {"thesis": thesis_job, "twin_csv": twin_csv_job, "twin_png": twin_png_job}


def helper_main(conn) -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the web process stops us (or its pipe closes)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        os.nice(NICE)
    except OSError:
        pass
    while True:
        try:
            op, job_id, args = conn.recv()
        except (EOFError, OSError):
            return
        if op == "stop":
            return
        last = [-1.0]

        def progress(f: float, job_id=job_id) -> None:
            if f - last[0] >= 0.01 or f >= 1.0:
                last[0] = f
                conn.send(("progress", job_id, float(f)))
        try:
            payload = OPS[op](args, progress)
        except Exception as err:   # reported to the caller; the helper goes on
            import traceback
            traceback.print_exc()
            conn.send(("error", job_id, f"{op}: {type(err).__name__}: {err}"))
        else:
            conn.send(("done", job_id, payload))


# ---------------------------------------------------------------------- in the web process
class JobError(Exception):
    pass


class Helper:
    """The web process's handle on the helper: `await call(op, args, progress)`; started on first use,
    restarted if it died."""

    def __init__(self):
        self.proc = None
        self.conn = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self.pending: dict[int, tuple[asyncio.Future, Callable | None]] = {}
        self.ids = 0
        self.lock = threading.Lock()

    def _ensure(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            return
        self.loop = asyncio.get_running_loop()
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=helper_main, args=(child,), name="dp-jobs", daemon=True)
        self.proc.start()
        child.close()
        threading.Thread(target=self._read, args=(self.conn,), name="dp-jobs-reader", daemon=True).start()

    def _read(self, conn) -> None:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            try:
                self.loop.call_soon_threadsafe(self._on_message, msg)
            except RuntimeError:
                return
        try:
            self.loop.call_soon_threadsafe(self._on_exit, conn)
        except RuntimeError:
            pass

    def _on_message(self, msg) -> None:
        kind, job_id, payload = msg
        fut, progress = self.pending.get(job_id, (None, None))
        if fut is None:
            return
        if kind == "progress":
            if progress is not None:
                progress(payload)
            return
        self.pending.pop(job_id, None)
        if fut.done():
            return
        if kind == "done":
            fut.set_result(payload)
        else:
            fut.set_exception(JobError(payload))

    def _on_exit(self, conn) -> None:
        if conn is not self.conn:
            return
        for job_id, (fut, _) in list(self.pending.items()):
            if not fut.done():
                fut.set_exception(JobError("the job process exited"))
        self.pending.clear()
        self.proc = None

    async def call(self, op: str, args: dict, progress: Callable[[float], None] | None = None) -> Any:
        self._ensure()
        self.ids += 1
        job_id = self.ids
        fut = asyncio.get_running_loop().create_future()
        self.pending[job_id] = (fut, progress)
        conn = self.conn

        def send() -> None:
            with self.lock:
                conn.send((op, job_id, args))
        await asyncio.to_thread(send)      # a large export must not hold up the event loop while it is piped
        return await fut

    def stop(self) -> None:
        if self.proc is None:
            return
        try:
            with self.lock:
                self.conn.send(("stop", None, {}))
        except (OSError, BrokenPipeError):
            pass
        self.proc.join(3.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(2.0)
        self.proc = None
