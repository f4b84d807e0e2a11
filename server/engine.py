"""The web process's side of the workers: sessions, requests, and the fan-out of frames to clients.

Sessions run in worker processes (server/host.py), spread over the cores, so the event loop here
only moves bytes: it never steps a simulation. Each worker is reached over one server.rpc.Channel.
"""
from __future__ import annotations

import asyncio
import functools
import hmac
import logging
import multiprocessing as mp
import secrets
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from server.commands import MAX_RATE
from server.errors import CommandError
from server.host import LATENESS_BUCKETS, Host, worker_main
from server.rpc import Channel
from server.streaming import ClientStream
from server.tasks import spawn

log = logging.getLogger("server.engine")
REQUEST_TIMEOUT_S = 15.0
VIEWER_RATE = 50.0   # Hz, the 3D view's frame rate
REAP_PERIOD_S = 30.0


@dataclass
class SessionRecord:
    id: str
    token: str
    scenario: str
    seed: int
    worker: Worker
    created: float = field(default_factory=time.monotonic)
    last_active: float = field(default_factory=time.monotonic)
    clients: dict[int, ClientStream] = field(default_factory=dict)
    rate: float = 0.0                 # publish rate asked of the worker
    latest: str | None = None         # latest frame (JSON text)
    latest_wall: float = 0.0
    frames_sent: int = 0              # by clients since gone, so the totals survive them
    frames_dropped: int = 0

    def token_ok(self, token: str | None) -> bool:
        return token is not None and hmac.compare_digest(token.encode(), self.token.encode())


class Worker:
    """One session worker: a spawned process (a thread with mode="thread", for debugging) and its channel."""

    def __init__(self, index: int, engine: Engine, mode: str):
        self.index = index
        self.mode = mode
        self.sessions: set[str] = set()
        self.stats: dict = {}
        self.ready: asyncio.Future = engine.loop.create_future()
        if mode == "process":
            ctx = mp.get_context("spawn")   # never fork a process that already runs threads
            conn, child = ctx.Pipe(duplex=True)
            self.proc: Any = ctx.Process(target=worker_main, args=(child, index, engine.use_dp, engine.log_level),
                                         name=f"dp-worker-{index}", daemon=True)
            self.proc.start()
            child.close()
        else:
            conn, child = mp.Pipe(duplex=True)
            self.proc = threading.Thread(target=_thread_worker, args=(child, index, engine.use_dp),
                                         name=f"dp-worker-{index}", daemon=True)
            self.proc.start()
        self.channel = Channel(conn, f"session worker {index}", engine.loop,
                               on_event=functools.partial(engine._on_event, self),
                               on_exit=functools.partial(engine._on_worker_exit, self))

    @property
    def alive(self) -> bool:
        return self.channel.alive

    @property
    def pid(self) -> int | None:
        return getattr(self.proc, "pid", None)


def _thread_worker(conn, index: int, use_dp: bool) -> None:
    try:
        Host(conn, index, use_dp).run()
    except (EOFError, OSError):
        pass
    finally:
        conn.close()


class Engine:
    def __init__(self, workers: int = 2, max_sessions: int = 100, mode: str = "process",
                 use_dp: bool = True, log_level: str = "INFO", max_clients_per_session: int = 32,
                 request_timeout: float = REQUEST_TIMEOUT_S):
        self.n_workers = max(1, workers)
        self.max_sessions = max_sessions
        self.max_clients = max_clients_per_session
        self.mode = mode
        self.use_dp = use_dp
        self.log_level = log_level
        self.request_timeout = request_timeout
        self.loop: asyncio.AbstractEventLoop = None   # type: ignore[assignment]
        self.workers: list[Worker] = []
        self.sessions: dict[str, SessionRecord] = {}
        self.dp_available = False
        self.dp_reason = ""
        self.viewer_session: str | None = None
        self.viewer_active = False
        self.counters = {"frames_sent": 0, "frames_dropped": 0, "commands": {}, "command_errors": 0,
                         "sessions_created": 0, "clients_total": 0}
        self.started = time.monotonic()
        self.stopping = False

    # ------------------------------------------------------------------ life cycle
    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self.workers = [Worker(i, self, self.mode) for i in range(self.n_workers)]
        infos = await asyncio.wait_for(asyncio.gather(*(w.ready for w in self.workers)), 60.0)
        self.dp_available = all(i["dp"] for i in infos)
        self.dp_reason = next((i["dp_reason"] for i in infos if not i["dp"]), "")
        if not self.dp_available:
            log.warning("DP system not attached: %s (mode, setpoint, gains, preset, allocation answer 503)",
                        self.dp_reason)

    async def stop(self) -> None:
        self.stopping = True
        for w in self.workers:
            try:
                w.channel.notify("stop")
            except CommandError:
                pass
        deadline = time.monotonic() + 3.0
        for w in self.workers:
            await asyncio.to_thread(w.proc.join, max(0.0, deadline - time.monotonic()))
            if self.mode == "process" and w.proc.is_alive():
                w.proc.terminate()
            w.channel.close("was stopped")

    def _on_worker_exit(self, w: Worker) -> None:
        if self.stopping or self.workers[w.index] is not w:
            return
        # A crashed worker takes its sessions with it; tell their clients and start a fresh worker.
        log.error("session worker %d exited; its %d sessions are lost; starting a new worker",
                  w.index, len(w.sessions))
        for sid in list(w.sessions):
            rec = self.sessions.pop(sid, None)
            if rec is not None:
                for c in list(rec.clients.values()):
                    c.close_session("its worker process exited")
        w.sessions.clear()
        spawn(self._respawn(w.index), name=f"respawn-worker-{w.index}")

    async def _respawn(self, index: int) -> None:
        w = Worker(index, self, self.mode)
        self.workers[index] = w
        try:
            await asyncio.wait_for(w.ready, 60.0)
            log.info("session worker %d restarted", index)
        except Exception:
            log.exception("session worker %d did not restart", index)

    def _on_event(self, w: Worker, kind: str, payload: Any) -> None:
        if kind == "frames":
            self._on_frames(payload)
        elif kind == "stats":
            w.stats = payload
        elif kind == "ready":
            if not w.ready.done():
                w.ready.set_result(payload)

    # ------------------------------------------------------------------ requests
    def submit(self, w: Worker, op: str, **args) -> asyncio.Future:
        """Send a request now (so requests keep their order); the future resolves with the reply."""
        return w.channel.submit(op, args)[1]

    async def request(self, w: Worker, op: str, **args) -> Any:
        return await w.channel.call(op, args, timeout=self.request_timeout)

    def get(self, sid: str) -> SessionRecord:
        rec = self.sessions.get(sid)
        if rec is None:
            raise CommandError(404, f"session: no session {sid!r}")
        return rec

    async def create(self, scenario: str, seed: int, twin: dict | None = None) -> SessionRecord:
        if len(self.sessions) >= self.max_sessions:
            raise CommandError(429, f"session limit reached: {len(self.sessions)} of {self.max_sessions} sessions "
                                    "are running; delete one (DELETE /api/sessions/{id}) or start the server "
                                    "with a higher --max-sessions")
        live = [w for w in self.workers if w.alive]
        if not live:
            raise CommandError(503, "no session worker is running")
        w = min(live, key=lambda w: len(w.sessions))
        sid = secrets.token_hex(4)
        while sid in self.sessions:
            sid = secrets.token_hex(4)
        rec = SessionRecord(sid, secrets.token_urlsafe(18), scenario, seed, w)
        # Reserve the slot before awaiting, so concurrent creates respect the limit.
        self.sessions[sid] = rec
        w.sessions.add(sid)
        try:
            await self.request(w, "create", sid=sid, scenario=scenario, seed=seed, twin=twin)
        except BaseException:
            self.sessions.pop(sid, None)
            w.sessions.discard(sid)
            # The worker may still create it (a timeout, a cancelled request): the delete queued behind
            # the create removes it there too, so no orphan session steps on unseen.
            if w.alive:
                try:
                    w.channel.notify("delete", {"sid": sid})
                except CommandError:
                    pass
            raise
        self.counters["sessions_created"] += 1
        log.info("session %s created: scenario %s, seed %d, worker %d", sid, scenario, seed, w.index)
        return rec

    async def delete(self, sid: str) -> bool:
        """Remove a session; False when it is already gone (a concurrent delete, the reaper, a worker exit)."""
        rec = self.sessions.pop(sid, None)
        if rec is None:
            return False
        rec.worker.sessions.discard(sid)
        self.counters["frames_sent"] += rec.frames_sent
        self.counters["frames_dropped"] += rec.frames_dropped
        for c in list(rec.clients.values()):
            c.close_session("it was deleted")
        if self.viewer_session == sid:
            self.set_viewer_session(next((s for s, r in self.sessions.items() if r.clients), None))
        try:
            await self.request(rec.worker, "delete", sid=sid)
        except CommandError:
            pass
        log.info("session %s deleted", sid)
        return True

    async def reap_idle(self, idle_timeout: float) -> list[str]:
        """One pass: remove the sessions without clients or commands for longer than idle_timeout s."""
        removed = []
        now = time.monotonic()
        for sid, rec in list(self.sessions.items()):
            if not rec.clients and now - rec.last_active > idle_timeout:
                if await self.delete(sid):
                    log.info("session %s idle for %.0f s: removed", sid, now - rec.last_active)
                    removed.append(sid)
        return removed

    async def run_reaper(self, idle_timeout: float, period: float | None = None) -> None:
        """Reap idle sessions for ever (idle_timeout 0 = never); a failed pass is logged, the next one runs."""
        period = period or min(REAP_PERIOD_S, idle_timeout or REAP_PERIOD_S)
        while True:
            await asyncio.sleep(period)
            if idle_timeout <= 0:
                continue
            try:
                await self.reap_idle(idle_timeout)
            except Exception:
                log.exception("idle-session reaper: pass failed")

    def submit_command(self, rec: SessionRecord, cmd: dict) -> asyncio.Future:
        rec.last_active = time.monotonic()
        kind = cmd["type"]
        self.counters["commands"][kind] = self.counters["commands"].get(kind, 0) + 1
        fut = self.submit(rec.worker, "command", sid=rec.id, cmd=cmd)
        fut.add_done_callback(self._count_error)
        return fut

    def _count_error(self, fut: asyncio.Future) -> None:
        if not fut.cancelled() and fut.exception() is not None:
            self.counters["command_errors"] += 1

    async def command(self, rec: SessionRecord, cmd: dict) -> dict:
        return await rec.worker.channel.wait(cmd["type"], self.submit_command(rec, cmd), self.request_timeout)

    async def summaries(self) -> dict[str, dict]:
        out: dict[str, dict] = {}
        replies = await asyncio.gather(*(self.request(w, "summary") for w in self.workers if w.alive),
                                       return_exceptions=True)
        for r in replies:
            if isinstance(r, dict):
                out.update(r)
        return out

    def summary(self, rec: SessionRecord, info: dict | None) -> dict:
        info = info or {}
        return {"id": rec.id, "scenario": info.get("scenario", rec.scenario), "seed": rec.seed,
                "t": info.get("t"), "step": info.get("step"), "mode": info.get("mode"),
                "paused": info.get("paused"), "speed": info.get("speed"), "clients": len(rec.clients),
                "behind_s": info.get("behind_s"), "dp": info.get("dp"), "error": info.get("error"),
                "worker": rec.worker.index, "twin": info.get("twin")}

    # ------------------------------------------------------------------ streaming
    def attach(self, rec: SessionRecord, client: ClientStream) -> None:
        if len(rec.clients) >= self.max_clients:
            raise CommandError(429, f"client limit reached: {self.max_clients} clients watch session {rec.id}")
        rec.clients[client.id] = client
        rec.last_active = time.monotonic()
        self.counters["clients_total"] += 1
        self.update_rate(rec)
        self.set_viewer_session(rec.id)    # the 3D view follows the session a browser opened last
        if rec.latest is not None:
            client.offer(rec.latest, rec.latest_wall, VIEWER_RATE, True)

    def detach(self, rec: SessionRecord, client: ClientStream) -> None:
        if rec.clients.pop(client.id, None) is not None:
            if rec.id in self.sessions:
                rec.frames_sent += client.sent
                rec.frames_dropped += client.dropped
            else:
                self.counters["frames_sent"] += client.sent
                self.counters["frames_dropped"] += client.dropped
        rec.last_active = time.monotonic()
        if rec.id in self.sessions:
            self.update_rate(rec)

    def set_viewer_active(self, active: bool) -> None:
        self.viewer_active = active
        if self.viewer_session in self.sessions:
            self.update_rate(self.sessions[self.viewer_session])

    def _desired_rate(self, rec: SessionRecord) -> float:
        rate = max([c.rate for c in rec.clients.values()], default=0.0)
        if self.viewer_active and self.viewer_session == rec.id:
            rate = max(rate, VIEWER_RATE)
        return min(rate, MAX_RATE)

    def update_rate(self, rec: SessionRecord) -> None:
        self._set_rate(rec, self._desired_rate(rec))

    def set_viewer_session(self, sid: str | None) -> None:
        old, self.viewer_session = self.viewer_session, sid
        for s in {old, sid}:
            if s in self.sessions:
                self.update_rate(self.sessions[s])

    def _set_rate(self, rec: SessionRecord, rate: float) -> None:
        if rate != rec.rate:
            rec.rate = rate
            if rate == 0:
                rec.latest = None     # no frames flow now: this one will go stale
            try:
                rec.worker.channel.notify("rate", {"sid": rec.id, "rate": rate})
            except CommandError:
                pass

    def _on_frames(self, frames: list) -> None:
        for sid, wall, text, pub_rate, force in frames:
            rec = self.sessions.get(sid)
            if rec is None:
                continue
            rec.latest = text
            rec.latest_wall = wall
            for c in rec.clients.values():
                c.offer(text, wall, pub_rate, force)

    # ------------------------------------------------------------------ metrics
    def lateness(self) -> tuple[list[int], float, int, float]:
        buckets = [0] * (len(LATENESS_BUCKETS) + 1)
        s, n, mx = 0.0, 0, 0.0
        for w in self.workers:
            st = w.stats
            if not st:
                continue
            buckets = [a + b for a, b in zip(buckets, st["buckets"])]
            s += st["lat_sum"]
            n += st["lat_count"]
            mx = max(mx, st["lat_max"])
        return buckets, s, n, mx
