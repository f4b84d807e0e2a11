"""The web process's side of the workers: sessions, requests, the fan-out of frames to clients, the
event logs, and the supervision of the workers.

Sessions run in worker processes (server/host.py), spread over the cores, so the event loop here
only moves bytes: it never steps a simulation. Each worker is reached over one server.rpc.Channel.

Supervision: a worker pings every BEAT_PERIOD_S from a thread and beats from its main loop. One that
is silent for HEARTBEAT_TIMEOUT_S (stopped, dead) or whose main loop has not beaten for STALL_TIMEOUT_S
(stuck) or whose pipe closes (exited) is killed and replaced, and its
sessions are restored on the replacement from what this process keeps of each session: its latest
checkpoint (a pickled copy the worker sends every CHECKPOINT_STEPS steps or CHECKPOINT_EVENTS log
entries) and the event log since. The simulation is deterministic, so replaying that log from the
checkpoint gives the state bit for bit; the clients stay attached and are told.

The event log of each session lives here (the worker sends every entry as it logs it), so reading it
never waits on a worker. It is bounded: LOG_KEEP entries per session in memory, each kept as its compact
JSON (~200 bytes; a dict of dicts costs ~1 kB). Older entries are dropped once a checkpoint covers them;
keeping them for good is the recording database's job (it takes over in `_on_log` and `_trim`).
"""
from __future__ import annotations

import asyncio
import contextlib
import functools
import hashlib
import hmac
import logging
import multiprocessing as mp
import os
import secrets
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import orjson

from server.commands import INSTRUCTOR_ONLY, MAX_RATE, WHILE_INSTRUCTOR_HAS_CONTROL
from server.errors import CommandError
from server.host import BEAT_PERIOD_S, LATENESS_BUCKETS, Host, worker_main
from server.limits import TokenBucket
from server.rpc import Channel
from server.streaming import ClientStream
from server.tasks import spawn

log = logging.getLogger("server.engine")
REQUEST_TIMEOUT_S = 15.0
SUMMARY_TIMEOUT_S = 2.0      # a list of sessions never waits longer on a worker; stale figures instead
VIEWER_RATE = 50.0           # Hz, the 3D view's frame rate
REAP_PERIOD_S = 30.0
HEARTBEAT_TIMEOUT_S = 1.5    # silent this long = stopped or dead: detected within 2 s with the check below
STALL_TIMEOUT_S = 5.0        # main loop without a beat this long = stuck
SUPERVISE_PERIOD_S = 0.1
START_TIMEOUT_S = 60.0       # a worker's imports and first DP system (a busy machine)
LOG_KEEP = 2000              # event-log entries kept in memory per session (see the module doc): ~0.5 MB
COMMAND_RATE = 100.0         # commands per second to one session, sustained (twice that at once); 429 beyond
MAX_IN_FLIGHT = 64           # commands of one session sent and not yet answered (costly ones queue up); 429 beyond


@dataclass
class SessionRecord:
    id: str
    token: str
    scenario: str
    seed: int
    worker: Worker
    twin: dict | None = None
    exercise: str | None = None       # the exercise it was started from
    trainee: str | None = None
    holder: str = "trainee"           # who steers: "trainee" (the control token) or "instructor"
    created: float = field(default_factory=time.monotonic)
    last_active: float = field(default_factory=time.monotonic)
    clients: dict[int, ClientStream] = field(default_factory=dict)
    rate: float = 0.0                 # publish rate asked of the worker
    latest: str | None = None         # latest frame (JSON text)
    latest_wall: float = 0.0
    frames_sent: int = 0              # by clients since gone, so the totals survive them
    frames_dropped: int = 0
    # The event log (entries as the worker logged them), its bound and the recovery state.
    log: list[bytes] = field(default_factory=list)   # each entry as JSON
    log_bytes: int = 0
    log_first: int = 0                # index of log[0] in the whole log
    head: dict | None = None          # the first entry's command: {type: session, scenario, seed, dp, twin?}
    checkpoint: dict | None = None    # {"step", "events", "blob"} from the worker
    step: int = 0                     # latest step index heard of (frames, beats, answers)
    paused: bool = False
    speed: float = 1.0
    error: str | None = None
    info: dict | None = None          # latest summary from the worker
    recovering: bool = False
    recoveries: int = 0
    in_flight: int = 0
    commands: TokenBucket = field(default_factory=lambda: TokenBucket(COMMAND_RATE, 2 * COMMAND_RATE))

    def token_ok(self, token: str | None) -> bool:
        return token is not None and hmac.compare_digest(token.encode(), self.token.encode())

    @property
    def log_count(self) -> int:
        return self.log_first + len(self.log)


class Worker:
    """One session worker: a spawned process (a thread with mode="thread", for debugging) and its channel."""

    def __init__(self, index: int, engine: Engine, mode: str):
        self.index = index
        self.mode = mode
        self.sessions: set[str] = set()
        self.stats: dict = {}
        self.info: dict = {}
        self.failed = False
        self.started = time.monotonic()
        self.last_beat = self.ready_at = self.started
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
        return self.channel.alive and not self.failed

    @property
    def healthy(self) -> bool:
        """Running, started, and heard from within a beat or two: a worker to give new work."""
        return (self.alive and self.ready.done()
                and time.monotonic() - self.channel.last_heard < 2 * BEAT_PERIOD_S + 0.25)

    @property
    def pid(self) -> int | None:
        return getattr(self.proc, "pid", None)

    def kill(self, reap: bool = True) -> None:
        """SIGKILL (works on a stopped process too) and reap, so no orphan process is left (reap=False:
        the caller reaps it, off the event loop)."""
        if self.mode != "process":
            return
        try:
            os.kill(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, TypeError):
            pass
        if reap:
            self.proc.join(2.0)


def _thread_worker(conn, index: int, use_dp: bool) -> None:
    try:
        Host(conn, index, use_dp).run()
    except (EOFError, OSError):
        pass
    finally:
        conn.close()


def log_entry(entry: dict) -> bytes:
    """One event-log entry as compact JSON, in a bytes object no larger than its text."""
    return bytes(memoryview(orjson.dumps(entry, option=orjson.OPT_SERIALIZE_NUMPY)))


class Engine:
    def __init__(self, workers: int = 2, max_sessions: int = 100, mode: str = "process",
                 use_dp: bool = True, log_level: str = "INFO", max_clients_per_session: int = 32,
                 request_timeout: float = REQUEST_TIMEOUT_S, command_rate: float = COMMAND_RATE):
        self.n_workers = max(1, workers)
        self.command_rate = command_rate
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
        self.dp_presets: list[str] = []
        self.gain_schema: dict | None = None
        self.viewer_session: str | None = None     # the session a console opened last (3D views on no session)
        self.viewer_active = False
        self.viewer_watched: set[str | None] = set()   # the sessions the 3D views show (None: viewer_session)
        self.counters = {"frames_sent": 0, "frames_dropped": 0, "commands": {}, "command_errors": 0,
                         "sessions_created": 0, "clients_total": 0, "worker_failures": 0,
                         "sessions_recovered": 0, "sessions_lost": 0}
        self.started = time.monotonic()
        self.stopping = False
        self.degraded: dict[int, str] = {}     # worker index -> why, while it is being replaced
        self._supervisor: asyncio.Task | None = None
        self._quick_failures: dict[int, int] = {}
        self.recorder = None     # server.store.Recorder: the recording database (None: not recorded)

    # ------------------------------------------------------------------ life cycle
    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self.workers = [Worker(i, self, self.mode) for i in range(self.n_workers)]
        infos = await asyncio.wait_for(asyncio.gather(*(w.ready for w in self.workers)), START_TIMEOUT_S)
        self.dp_available = all(i["dp"] for i in infos)
        self.dp_reason = next((i["dp_reason"] for i in infos if not i["dp"]), "")
        self.dp_presets = infos[0].get("presets", [])
        self.gain_schema = infos[0].get("gain_schema")
        if not self.dp_available:
            log.warning("DP system not attached: %s (mode, setpoint, gains, preset, allocation answer 503)",
                        self.dp_reason)
        self._supervisor = spawn(self._supervise(), name="worker-supervisor")

    async def stop(self) -> None:
        self.stopping = True
        if self.recorder is not None:
            for rec in self.sessions.values():
                self.recorder.end(rec.id, rec.step, "the server stopped")
        if self._supervisor is not None:
            self._supervisor.cancel()
        for w in self.workers:
            try:
                w.channel.notify("stop")
            except CommandError:
                pass
        deadline = time.monotonic() + 2.0
        for w in self.workers:
            await asyncio.to_thread(w.proc.join, max(0.0, deadline - time.monotonic()))
            if self.mode == "process" and w.proc.is_alive():
                w.kill()
            w.channel.close("was stopped")

    def tell_clients(self, msg: dict, close: bool = False) -> None:
        """A message to every client (e.g. the server shutting down); close: end their streams too."""
        for rec in self.sessions.values():
            for c in list(rec.clients.values()):
                c.send_message(msg)
                if close:
                    c.end()

    # ------------------------------------------------------------------ supervision
    async def _supervise(self) -> None:
        while not self.stopping:
            await asyncio.sleep(SUPERVISE_PERIOD_S)
            now = time.monotonic()
            for w in list(self.workers):
                if w.failed or not w.ready.done():
                    if not w.failed and now - w.started > START_TIMEOUT_S:
                        self._fail(w, f"did not start within {START_TIMEOUT_S:g} s")
                    continue
                silent, stalled = now - w.channel.last_heard, now - max(w.last_beat, w.ready_at)
                if self.mode == "process" and silent > HEARTBEAT_TIMEOUT_S:
                    self._fail(w, f"hung: no heartbeat for {silent:.1f} s")
                elif self.mode == "process" and stalled > STALL_TIMEOUT_S:
                    self._fail(w, f"stuck: its main loop has not run for {stalled:.1f} s")
                elif self.mode == "process" and not w.proc.is_alive():
                    self._fail(w, f"exited with code {w.proc.exitcode}")

    def _on_worker_exit(self, w: Worker) -> None:
        if not self.stopping:
            self._fail(w, "exited")

    def _fail(self, w: Worker, why: str) -> None:
        """Kill a hung or dead worker, start its replacement and restore its sessions there."""
        if w.failed or self.stopping or self.workers[w.index] is not w:
            return
        w.failed = True
        self.counters["worker_failures"] += 1
        self.degraded[w.index] = f"session worker {w.index} {why}; replacing it"
        lost = [self.sessions[sid] for sid in w.sessions if sid in self.sessions]
        log.error("session worker %d (pid %s) %s: killing it, restoring its %d sessions on a new worker",
                  w.index, w.pid, why, len(lost))
        for rec in lost:
            rec.recovering = True
        w.kill(reap=False)               # reaped by _replace, in a thread
        w.channel.close(why)             # every request still waiting on it fails now (503)
        w.sessions.clear()
        spawn(self._replace(w.index, lost), name=f"replace-worker-{w.index}")

    async def _replace(self, index: int, lost: list[SessionRecord]) -> None:
        t0 = time.monotonic()
        old = self.workers[index]
        if self.mode == "process":
            await asyncio.to_thread(old.proc.join, 5.0)
        if not old.ready.done():             # it failed before it was ready: do not respawn in a tight loop
            self._quick_failures[index] = self._quick_failures.get(index, 0) + 1
            await asyncio.sleep(min(10.0, 0.5 * 2 ** self._quick_failures[index]))
        else:
            self._quick_failures[index] = 0
        if self.stopping:
            return
        new = Worker(index, self, self.mode)
        self.workers[index] = new
        try:
            await asyncio.wait_for(asyncio.shield(new.ready), START_TIMEOUT_S)
        except Exception as err:
            log.error("session worker %d did not restart: %s", index, err)
            new.failed = True
        for rec in lost:
            if rec.id not in self.sessions:
                continue                  # deleted meanwhile
            target = new if new.alive else next((w for w in self.workers if w.healthy), None)
            await self._restore(rec, target)
        if new.alive:
            self.degraded.pop(index, None)
            log.info("session worker %d replaced in %.1f s; %d sessions restored", index, time.monotonic() - t0,
                     len(lost))

    async def _restore(self, rec: SessionRecord, w: Worker | None) -> None:
        ck = rec.checkpoint
        start = ck["events"] if ck is not None else 1
        if start < rec.log_first:
            why = "its event log since the last checkpoint is no longer in memory"
        elif rec.head is None:
            why = "its event log has no head entry"
        elif w is None:
            why = "no session worker is running"
        else:
            why = ""
        until = rec.step                  # at least every logged entry's step (_on_log)
        args = {"sid": rec.id, "head": rec.head, "checkpoint": ck,
                "events": [orjson.loads(b) for b in rec.log[max(0, start - rec.log_first):]], "until_step": until,
                "paused": rec.paused, "speed": rec.speed, "n_events": rec.log_count, "holder": rec.holder}
        if not why:
            try:
                await w.channel.call("restore", args, timeout=self.request_timeout)
            except CommandError as err:
                why = err.message
        if not why and rec.id not in self.sessions:       # deleted while it was being restored
            with contextlib.suppress(CommandError):
                w.channel.notify("delete", {"sid": rec.id})
            return
        if why:
            log.error("session %s could not be restored: %s", rec.id, why)
            self.counters["sessions_lost"] += 1
            self._drop(rec, f"its worker failed and it could not be restored ({why})")
            return
        rec.worker = w
        w.sessions.add(rec.id)
        rec.recovering = False
        rec.recoveries += 1
        rec.step = until
        self.counters["sessions_recovered"] += 1
        rate, rec.rate = rec.rate, 0.0
        self._set_rate(rec, rate)
        for c in list(rec.clients.values()):
            c.send_message({"type": "notice", "event": "recovered", "step": until,
                            "message": f"session: recovered after worker failure (replayed to step {until})"})
        log.info("session %s restored on worker %d at step %d", rec.id, w.index, until)

    def _drop(self, rec: SessionRecord, why: str) -> None:
        if self.sessions.pop(rec.id, None) is None:
            return
        rec.worker.sessions.discard(rec.id)
        if self.recorder is not None:
            self.recorder.end(rec.id, rec.step, why)
        for c in list(rec.clients.values()):
            c.close_session(why)

    @property
    def health(self) -> dict:
        return {"ok": not self.degraded and all(w.alive for w in self.workers),
                "degraded": list(self.degraded.values()),
                "workers": [{"index": w.index, "pid": w.pid, "alive": w.alive, "ready": w.ready.done(),
                             "sessions": len(w.sessions), "worker_sessions": w.stats.get("sessions"),
                             "heard_s": round(time.monotonic() - w.channel.last_heard, 3)} for w in self.workers]}

    # ------------------------------------------------------------------ events from the workers
    def _on_event(self, w: Worker, kind: str, payload: Any) -> None:
        if kind == "frames":
            self._on_frames(payload)
        elif kind == "log":
            self._on_log(payload)
        elif kind == "ping":
            pass                          # the channel noted the time
        elif kind == "beat":
            w.last_beat = time.monotonic()
            for sid, step in payload.items():
                rec = self.sessions.get(sid)
                if rec is not None and rec.worker is w:
                    rec.step = max(rec.step, step)
                    if self.recorder is not None:
                        self.recorder.seen(sid, rec.step)
        elif kind == "checkpoint":
            self._on_checkpoint(w, payload)
        elif kind == "stats":
            w.stats = payload
        elif kind == "ready":
            if not w.ready.done():
                w.ready_at = time.monotonic()
                w.ready.set_result(payload)

    def _on_log(self, rows: list) -> None:
        for sid, entry in rows:
            rec = self.sessions.get(sid)
            if rec is None:
                continue
            # A copy of exact size: orjson's own bytes keep its 4 kB output buffer, so 2000 kept entries of
            # ~150 B would hold 8 MB per session instead of 0.3 MB.
            text = log_entry(entry)
            rec.log.append(text)
            rec.log_bytes += len(text)
            if self.recorder is not None:
                self.recorder.event(sid, rec.log_count - 1, text, entry)
            cmd = entry["command"]
            kind = cmd.get("type")
            if kind == "session" and rec.head is None:
                rec.head = cmd
            if kind == "control" and entry["result"].get("ok", True):
                rec.holder = cmd["holder"]
            if entry["result"].get("ok", True):
                if kind == "pause":
                    rec.paused = True
                elif kind == "resume":
                    rec.paused = False
                elif kind == "speed":
                    rec.speed = float(cmd["factor"])
            if kind == "error":
                rec.error = entry["result"].get("error")
            rec.step = max(rec.step, entry["step"])
            if len(rec.log) > LOG_KEEP * 5 // 4:
                self._trim(rec)

    def _trim(self, rec: SessionRecord) -> None:
        """Keep LOG_KEEP entries, but never one the restore still needs (after the latest checkpoint)."""
        needed = rec.checkpoint["events"] if rec.checkpoint is not None else 0
        drop = min(len(rec.log) - LOG_KEEP, needed - rec.log_first)
        if drop > 0:
            rec.log_bytes -= sum(len(b) for b in rec.log[:drop])
            del rec.log[:drop]
            rec.log_first += drop

    def _on_checkpoint(self, w: Worker, ck: dict) -> None:
        rec = self.sessions.get(ck["sid"])
        if rec is None or rec.worker is not w:
            return
        rec.checkpoint = ck
        if self.recorder is not None:
            self.recorder.checkpoint(rec.id, ck["step"], ck["events"], ck["blob"])
        if len(rec.log) > LOG_KEEP:
            self._trim(rec)

    def events(self, rec: SessionRecord, since: int, limit: int) -> tuple[list[bytes], int]:
        """Entries [since, since + limit) still in memory (JSON each), and the index of the first one kept."""
        lo = max(since, rec.log_first) - rec.log_first
        return rec.log[lo:lo + limit], rec.log_first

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

    def _check_reachable(self, rec: SessionRecord) -> None:
        if rec.recovering:
            raise CommandError(503, f"session: {rec.id} is being restored after its worker failed; retry in a "
                                    "moment")

    async def state(self, rec: SessionRecord) -> str:
        """The session's latest state frame (JSON text); its step is one a restore must reach."""
        text, step = await self.session_request(rec, "state")
        rec.step = max(rec.step, step)
        return text

    async def session_request(self, rec: SessionRecord, op: str, **args) -> Any:
        self._check_reachable(rec)
        return await self.request(rec.worker, op, sid=rec.id, **args)

    async def create(self, scenario: str, seed: int, twin: dict | None = None, exercise: dict | None = None,
                     trainee: str | None = None) -> SessionRecord:
        """A new session on the least busy healthy worker. If that worker fails before it answers, the
        create is tried once more on a healthy one (the replacement, with one worker)."""
        extra = {"exercise": exercise, "trainee": trainee}
        try:
            return await self._create_on(self._pick_worker(), scenario, seed, twin, **extra)
        except CommandError as err:
            if err.status != 503 or self.stopping:
                raise
        deadline = time.monotonic() + START_TIMEOUT_S / 4
        while not any(w.healthy for w in self.workers):
            if time.monotonic() > deadline:
                raise CommandError(503, "no session worker is ready (one is being replaced after a failure); "
                                        "retry in a few seconds")
            await asyncio.sleep(0.1)
        return await self._create_on(self._pick_worker(), scenario, seed, twin, **extra)

    def _pick_worker(self) -> Worker:
        if len(self.sessions) >= self.max_sessions:
            raise CommandError(429, f"session limit reached: {len(self.sessions)} of {self.max_sessions} sessions "
                                    "are running; delete one (DELETE /api/sessions/{id}) or start the server "
                                    "with a higher --max-sessions")
        live = [w for w in self.workers if w.healthy]
        if not live:
            raise CommandError(503, "no session worker is ready (one is being replaced after a failure); retry in "
                                    "a few seconds")
        return min(live, key=lambda w: len(w.sessions))

    async def _create_on(self, w: Worker, scenario: str, seed: int, twin: dict | None, exercise: dict | None = None,
                         trainee: str | None = None) -> SessionRecord:
        sid = secrets.token_hex(4)
        while sid in self.sessions:
            sid = secrets.token_hex(4)
        rec = SessionRecord(sid, secrets.token_urlsafe(18), scenario, seed, w, twin,
                            exercise=exercise["name"] if exercise else None, trainee=trainee,
                            commands=TokenBucket(self.command_rate, 2 * self.command_rate))
        # Reserve the slot before awaiting, so concurrent creates respect the limit.
        self.sessions[sid] = rec
        w.sessions.add(sid)
        # The worker refuses a create that reaches it after the deadline (CLOCK_MONOTONIC is system-wide),
        # so a create this side gave up on never starts there late.
        deadline = time.monotonic() + self.request_timeout
        try:
            info = await self.request(w, "create", sid=sid, scenario=scenario, seed=seed, twin=twin,
                                      deadline=deadline, exercise=exercise, trainee=trainee)
        except BaseException:
            self.sessions.pop(sid, None)
            w.sessions.discard(sid)
            # It may be on its way in the worker (a timeout, a cancelled request): the delete queued behind
            # the create removes it there too.
            if w.alive:
                try:
                    w.channel.notify("delete", {"sid": sid})
                except CommandError:
                    pass
            raise
        rec.info = info
        self.counters["sessions_created"] += 1
        if self.recorder is not None:
            self._record_session(rec, info)
            await self.recorder.flush()        # the recording exists before the client knows the session
        log.info("session %s created: scenario %s, seed %d, worker %d", sid, scenario, seed, w.index)
        return rec

    def _record_session(self, rec: SessionRecord, info: dict) -> None:
        from sim.config import catalog
        scen = catalog().scenarios.get(rec.scenario)
        self.recorder.session({
            "id": rec.id, "scenario": rec.scenario, "seed": rec.seed, "exercise": rec.exercise,
            "trainee": rec.trainee, "head": orjson.dumps(rec.head).decode() if rec.head else "{}",
            "started_at": time.time(), "vessel": scen.vessel if scen is not None else None,
            "twin": orjson.dumps(rec.twin).decode() if rec.twin is not None else None,
            "token_hash": hashlib.sha256(rec.token.encode()).hexdigest(), "origin": "live",
            "last_step": rec.step, "dt": scen.simulation.dt if scen is not None else None})

    async def delete(self, sid: str) -> bool:
        """Remove a session; False when it is already gone (a concurrent delete, the reaper, a worker exit)."""
        rec = self.sessions.pop(sid, None)
        if rec is None:
            return False
        rec.worker.sessions.discard(sid)
        if self.recorder is not None:
            self.recorder.end(sid, rec.step, "deleted")
        self.counters["frames_sent"] += rec.frames_sent
        self.counters["frames_dropped"] += rec.frames_dropped
        for c in list(rec.clients.values()):
            c.close_session("it was deleted")
        if self.viewer_session == sid:
            self.set_viewer_session(next((s for s, r in self.sessions.items() if r.clients), None))
        if not rec.recovering:
            try:
                await self.request(rec.worker, "delete", sid=sid)
            except CommandError:
                pass
        if self.recorder is not None:
            await self.recorder.flush()          # its recording says it ended before the answer does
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

    def authorize(self, rec: SessionRecord, kind: str, instructor: bool) -> None:
        """The roles: the instructor's own commands, and the trainee's refused while the instructor has control."""
        if instructor:
            return
        if kind in INSTRUCTOR_ONLY:
            raise CommandError(403, f"{kind}: only the instructor may send this (X-Control-Token: the instructor's "
                                    "token, --instructor-token)")
        if rec.holder == "instructor" and kind not in WHILE_INSTRUCTOR_HAS_CONTROL:
            raise CommandError(409, f"control: the instructor has control of session {rec.id}; the trainee's "
                                    f"commands ({kind}) are refused until the instructor hands control back")

    def submit_command(self, rec: SessionRecord, cmd: dict, instructor: bool = False) -> asyncio.Future:
        self._check_reachable(rec)
        self.authorize(rec, cmd["type"], instructor)
        if rec.in_flight >= MAX_IN_FLIGHT:
            raise CommandError(429, f"{cmd['type']}: {rec.in_flight} commands of session {rec.id} are still being "
                                    "applied; wait for their answers")
        if not rec.commands.take():
            raise CommandError(429, f"{cmd['type']}: more than {self.command_rate:g} commands per second to session "
                                    f"{rec.id}; slow down")
        rec.last_active = time.monotonic()
        kind = cmd["type"]
        self.counters["commands"][kind] = self.counters["commands"].get(kind, 0) + 1
        if cmd["type"] == "control":
            rec.holder = cmd["holder"]        # at once: a trainee's command right behind it is refused
        fut = self.submit(rec.worker, "command", sid=rec.id, cmd=cmd, by="instructor" if instructor else "trainee")
        rec.in_flight += 1
        fut.add_done_callback(functools.partial(self._command_done, rec))
        if self.recorder is not None:       # answered once its log entries are committed (server/store.py)
            return self.recorder.durable(fut)
        return fut

    def _command_done(self, rec: SessionRecord, fut: asyncio.Future) -> None:
        rec.in_flight -= 1
        if fut.cancelled():
            return
        if fut.exception() is not None:
            self.counters["command_errors"] += 1
        else:
            rec.step = max(rec.step, fut.result()["step"])

    async def command(self, rec: SessionRecord, cmd: dict, instructor: bool = False) -> dict:
        return await rec.worker.channel.wait(cmd["type"], self.submit_command(rec, cmd, instructor),
                                             self.request_timeout)

    async def summaries(self) -> dict[str, dict]:
        """The workers' figures for their sessions; a worker that does not answer in SUMMARY_TIMEOUT_S
        leaves the figures it gave last."""
        workers = [w for w in self.workers if w.healthy]
        replies = await asyncio.gather(*(w.channel.call("summary", timeout=SUMMARY_TIMEOUT_S) for w in workers),
                                       return_exceptions=True)
        for r in replies:
            if isinstance(r, dict):
                for sid, info in r.items():
                    if sid in self.sessions:
                        self.sessions[sid].info = info
        return {sid: rec.info for sid, rec in self.sessions.items() if rec.info is not None}

    def summary(self, rec: SessionRecord, info: dict | None) -> dict:
        info = info or {}
        return {"id": rec.id, "scenario": info.get("scenario", rec.scenario), "seed": rec.seed,
                "t": info.get("t"), "step": info.get("step"), "mode": info.get("mode"),
                "paused": info.get("paused"), "speed": info.get("speed"), "clients": len(rec.clients),
                "behind_s": info.get("behind_s"), "dp": info.get("dp"), "error": info.get("error"),
                "worker": rec.worker.index, "twin": info.get("twin", rec.twin), "recovering": rec.recovering,
                "recoveries": rec.recoveries, "events": rec.log_count, "trainee": rec.trainee,
                "exercise": rec.exercise, "holder": rec.holder, "last_action": info.get("last_action")}

    # ------------------------------------------------------------------ streaming
    def attach(self, rec: SessionRecord, client: ClientStream) -> None:
        if len(rec.clients) >= self.max_clients:
            raise CommandError(429, f"client limit reached: {self.max_clients} clients watch session {rec.id}")
        rec.clients[client.id] = client
        rec.last_active = time.monotonic()
        self.counters["clients_total"] += 1
        self.update_rate(rec)
        if not client.instructor:          # the instructor's grid watches every session: not a console
            self.set_viewer_session(rec.id)    # a 3D view on no session follows the one a console opened last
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

    def set_viewer_active(self, active: bool, watched: set | None = None) -> None:
        old = self.viewer_watched | {self.viewer_session}
        self.viewer_active = active
        self.viewer_watched = set(watched) if watched is not None else ({None} if active else set())
        for sid in old | self.viewer_watched | {self.viewer_session}:
            if sid in self.sessions:
                self.update_rate(self.sessions[sid])

    def _desired_rate(self, rec: SessionRecord) -> float:
        rate = max([c.rate for c in rec.clients.values()], default=0.0)
        if self.viewer_active and (rec.id in self.viewer_watched or
                                   (None in self.viewer_watched and self.viewer_session == rec.id)):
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
            if rec.recovering:
                return                # the restore sends it
            try:
                rec.worker.channel.notify("rate", {"sid": rec.id, "rate": rate})
            except CommandError:
                pass

    def _on_frames(self, frames: list) -> None:
        for sid, wall, text, pub_rate, force, step in frames:
            rec = self.sessions.get(sid)
            if rec is None:
                continue
            rec.latest = text
            rec.latest_wall = wall
            rec.step = max(rec.step, step)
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
