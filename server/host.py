"""A worker: steps its share of the sessions in real time and publishes state frames.

Runs in its own process (or a thread, for debugging), talking to the web process over one
multiprocessing Pipe. Each session is anchored to the monotonic clock: step k is due at
    anchor_wall + (k − anchor_step) · dt / speed,
so the simulated time never drifts from wall-clock time however long it runs; the loop only decides
*when* Simulation.step() runs, never what it computes. Lateness of a step = the wall time it
finished − the time it was due.

Requests (server/rpc.py): op ∈ create, restore, delete, command, state, gains, twin_log, summary, rate, stop.
Events out: "frames" [(sid, wall, text, pub_rate, force, step)] · "log" [(sid, entry)] every event-log entry,
before the answer of the request that made it · "checkpoint" {sid, step, events, blob} · "beat" {sid: step}
every BEAT_PERIOD_S from the main loop · "ping" every BEAT_PERIOD_S from a thread of its own · "stats" {...}
once a second · "ready" {...} at start.

The web process's hang detector (server/engine.py) takes silence (no ping: the process is stopped or
dead) within HEARTBEAT_TIMEOUT_S, and a main loop without beats (stuck in one request or step) within
STALL_TIMEOUT_S: the two are apart so that a long but legitimate pass on a CPU-starved machine is not
taken for a hang.
"""
from __future__ import annotations

import bisect
import json
import logging
import math
import threading
import time
from typing import Any

import orjson

from server.commands import LOG_ONLY
from server.errors import CommandError
from server.rpc import answer, event
from server.session import Session, _jsonable, load_dp_class
from sim.config import ConfigError

log = logging.getLogger("server.host")

# Histogram buckets of the step lateness [s] (Prometheus `le` bounds; +Inf implied).
LATENESS_BUCKETS = (0.0005, 0.001, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06,
                    0.1, 0.25, 0.5, 1.0, 2.5)
MAX_CATCHUP_STEPS = 5      # per session per pass: passes stay short, so commands and frames keep flowing
MAX_BEHIND_S = 1.0         # further behind than this and the session is re-anchored (an overrun)
STATS_PERIOD_S = 1.0
IDLE_FRAME_S = 1.0         # a paused session still sends a frame this often (clients' liveness watchdogs)
# Shortest sleep between passes. Sessions' step times are staggered, so without a floor the loop would wake
# for every single step and pay an O(sessions) pass each time (O(N²) per second); a 2 ms floor batches the
# due steps of many sessions into one pass and adds at most 2 ms of lateness (one control period is 40 ms).
MIN_SLEEP_S = 0.002
BEAT_PERIOD_S = 0.25
DRAIN_BUDGET_S = 0.01      # requests answered per pass of the loop, at most this long (one step is ~0.2 ms)
# A checkpoint of a session (server/session.py Session.checkpoint, ~50 kB, ~2 ms) every this many steps or
# log entries bounds both what the web process keeps of its log and the replay a restore needs (1000 steps
# at ~0.2 ms each: 0.2 s).
CHECKPOINT_STEPS = 1000
CHECKPOINT_EVENTS = 500


def dumps(obj) -> str:
    """Compact JSON; orjson is ~15x faster than json for a 4 kB frame, and its floats round-trip exactly."""
    try:
        return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY).decode()
    except TypeError:
        return json.dumps(obj, separators=(",", ":"))


class RunningSession:
    """A Session plus its real-time clock and publishing schedule."""

    def __init__(self, session: Session, now: float):
        self.s = session
        self.dt = session.sim.dt
        self.paused = False
        self.speed = 1.0
        self.pub_rate = 0.0
        self.next_pub = now
        self.last_pub_wall = -math.inf
        self.dirty = True          # something changed that a frame should show
        self.prompt = False        # a command arrived: publish right after the next GNC update
        self.prompt_ready = False
        self.overruns = 0
        self.ckpt_step = session.sim.step_count
        self.ckpt_events = session.n_events
        self.anchor(now)

    def anchor(self, now: float) -> None:
        self.anchor_wall = now
        self.anchor_step = self.s.sim.step_count

    def due_wall(self, k: int) -> float:
        """Wall time at which the state of step k is due."""
        return self.anchor_wall + (k - self.anchor_step) * self.dt / self.speed

    def next_due(self) -> float:
        return math.inf if self.paused else self.due_wall(self.s.sim.step_count + 1)

    def behind(self, now: float) -> float:
        return 0.0 if self.paused else max(0.0, now - self.next_due())

    def info(self, now: float) -> dict:
        sim = self.s.sim
        return {"id": self.s.id, "scenario": self.s.scenario, "seed": self.s.seed, "t": sim.t,
                "step": sim.step_count, "mode": self.s.mode, "paused": self.paused, "speed": self.speed,
                "behind_s": self.behind(now), "dp": self.s.dp is not None, "error": self.s.error,
                "events": self.s.n_events, "twin": self.s.twin, "trainee": self.s.trainee,
                "holder": self.s.holder, "last_action": self.s.last_action,
                "exercise": self.s.progress.ex.name if self.s.progress is not None else None}


class LockedConn:
    """The worker's end of the pipe, shared by the main loop and the ping thread: one send at a time."""

    def __init__(self, conn):
        self.conn = conn
        self.lock = threading.Lock()

    def send(self, msg) -> None:
        with self.lock:
            self.conn.send(msg)

    def __getattr__(self, name):
        return getattr(self.conn, name)


class Host:
    def __init__(self, conn, index: int = 0, use_dp: bool = True, clock=time.monotonic):
        self.conn = LockedConn(conn)
        self.index = index
        self.use_dp = use_dp
        self.clock = clock
        self.sessions: dict[str, RunningSession] = {}
        self.running = True
        self.steps = 0
        self.overruns = 0
        self.buckets = [0] * (len(LATENESS_BUCKETS) + 1)
        self.lat_sum = 0.0
        self.lat_count = 0
        self.lat_max = 0.0          # over the last stats period
        self.next_stats = 0.0
        self.next_beat = 0.0
        self.out_frames: list[tuple] = []
        self.checkpoint_errors = 0
        self.to_ship: set[str] = set()      # sessions with log entries not sent yet

    # ------------------------------------------------------------------ main loop
    def run(self) -> None:
        threading.Thread(target=self._ping, name="ping", daemon=True).start()
        event(self.conn, "ready", self._ready())
        timeout = 0.0
        while self.running:
            if self.conn.poll(max(0.0, timeout)):
                self._drain()
            now = self.clock()
            self._step_due(now)
            self._ship()
            self._publish(self.clock())
            self._beat()
            if now >= self.next_stats:
                self._send_stats(now)
            if not self.running:
                break
            nxt = min([rs.next_due() for rs in self.sessions.values()] + [self.next_stats, self.next_beat] +
                      [rs.next_pub for rs in self.sessions.values() if rs.dirty and rs.pub_rate > 0] +
                      [rs.last_pub_wall + IDLE_FRAME_S for rs in self.sessions.values()
                       if rs.paused and rs.pub_rate > 0])
            timeout = min(max(nxt - self.clock(), MIN_SLEEP_S), 0.5)

    def _drain(self) -> None:
        """Answer the requests waiting, for at most DRAIN_BUDGET_S: a flood of (costly) commands then
        queues up in the pipe instead of stopping the clock of every session here."""
        end = self.clock() + DRAIN_BUDGET_S
        while self.running and self.conn.poll(0) and self.clock() < end:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                self.running = False
                return
            op, req_id, args = msg
            answer(self.conn, req_id, f"worker {self.index}: {op}", self._dispatch, op, args)

    def _dispatch(self, op: str, args: dict) -> Any:
        try:
            return getattr(self, "op_" + op)(**args)
        finally:
            self._ship()          # the log entries a request made go out before its answer

    def _ready(self) -> dict:
        """What the web process learns at start: the DP system, its preset names and gain schema."""
        cls, reason = load_dp_class()
        out = {"index": self.index, "dp": cls is not None, "dp_reason": reason, "presets": [], "gain_schema": None}
        if cls is not None and self.use_dp:
            try:
                from sim.config import catalog, load_vessel
                scen = next(iter(catalog().scenarios.values()))
                dp = cls(load_vessel(scen.vessel), scen)
                out.update(presets=list(dp.presets()), gain_schema=_jsonable(dp.gain_schema()))
            except Exception as err:          # no valid scenario file must not stop the worker
                log.warning("no preset names and gain schema at start: %s", err)
        return out

    def _ping(self) -> None:
        """Proof of life from a thread of its own: stops only with the process (SIGSTOP, SIGKILL, exit)."""
        while self.running:
            try:
                event(self.conn, "ping", None)
            except (OSError, ValueError):
                return
            time.sleep(BEAT_PERIOD_S)

    def _beat(self, force: bool = False) -> None:
        now = self.clock()
        if force or now >= self.next_beat:
            self.next_beat = now + BEAT_PERIOD_S
            event(self.conn, "beat", {sid: rs.s.sim.step_count for sid, rs in self.sessions.items()})

    def _ship(self) -> None:
        """Send the sessions' new log entries, then any checkpoint that is due (in that order, so a
        checkpoint always covers exactly the entries before it)."""
        if not self.to_ship:
            return
        sids = list(self.to_ship)
        self.to_ship.clear()              # in place: the sessions' on_log hooks hold this set's add
        rows = []
        for sid in sids:
            rs = self.sessions.get(sid)
            if rs is not None and rs.s.events:
                rows += [(sid, e) for e in rs.s.events]
                rs.s.events.clear()
        if rows:
            event(self.conn, "log", rows)
        for sid in sids:
            rs = self.sessions.get(sid)
            if rs is not None and rs.s.n_events - rs.ckpt_events >= CHECKPOINT_EVENTS:
                self._checkpoint(rs)

    def _add(self, rs: RunningSession) -> None:
        """A session starts running here (created or restored)."""
        rs.s.on_log = self.to_ship.add
        self.sessions[rs.s.id] = rs
        if rs.s.events:
            self.to_ship.add(rs.s.id)

    def _checkpoint_if_due(self, rs: RunningSession) -> None:
        if rs.s.sim.step_count - rs.ckpt_step >= CHECKPOINT_STEPS:
            self._ship()          # entries first: the checkpoint covers them
            self._checkpoint(rs)

    def _checkpoint(self, rs: RunningSession) -> None:
        rs.ckpt_step, rs.ckpt_events = rs.s.sim.step_count, rs.s.n_events
        try:
            blob = rs.s.checkpoint()
        except Exception as err:      # recovery then replays from the seed, as long as the log allows
            self.checkpoint_errors += 1
            if self.checkpoint_errors == 1:
                log.warning("session %s: no checkpoint (%s: %s)", rs.s.id, type(err).__name__, err)
            return
        event(self.conn, "checkpoint", {"sid": rs.s.id, "step": rs.ckpt_step, "events": rs.ckpt_events,
                                        "blob": blob})

    def _step_due(self, now: float) -> None:
        for rs in list(self.sessions.values()):
            if rs.paused:
                continue
            sim = rs.s.sim
            due = rs.due_wall(sim.step_count + 1)
            if now - due > MAX_BEHIND_S:
                # Cannot keep up (CPU starved or a speed-up too high): skip ahead instead of spiralling.
                rs.overruns += 1
                self.overruns += 1
                rs.anchor(now)
                continue
            n = 0
            while due <= now and n < MAX_CATCHUP_STEPS:
                if not self._step(rs):
                    break
                t_done = self.clock()
                self._record_lateness(t_done - due)
                n += 1
                if rs.prompt and (sim.step_count - 1) % sim.control_every == 0:
                    rs.prompt, rs.prompt_ready = False, True   # the GNC has acted on the command
                due = rs.due_wall(sim.step_count + 1)
            if n:
                rs.dirty = True
                self._checkpoint_if_due(rs)
            if self.clock() >= self.next_stats:      # timely stats even when a pass is long
                self._send_stats(self.clock())
            self._beat()

    def _step(self, rs: RunningSession) -> bool:
        try:
            rs.s.sim.step()
            if rs.s.progress is not None:
                rs.s.after_step()
        except Exception as err:   # a failing session stops; the others go on
            log.exception("session %s failed at step %d", rs.s.id, rs.s.sim.step_count)
            rs.s.error = f"{type(err).__name__}: {err}"
            rs.paused = True
            rs.dirty = True
            rs.s.log_error(rs.s.error)
            return False
        self.steps += 1
        return True

    def _record_lateness(self, late: float) -> None:
        late = max(0.0, late)
        self.buckets[bisect.bisect_left(LATENESS_BUCKETS, late)] += 1
        self.lat_sum += late
        self.lat_count += 1
        if late > self.lat_max:
            self.lat_max = late

    # ------------------------------------------------------------------ frames
    def _frame(self, rs: RunningSession, now: float) -> str:
        snap = rs.s.sim.snapshot()
        snap["session"] = {"id": rs.s.id, "paused": rs.paused, "speed": rs.speed, "behind_s": rs.behind(now),
                           "error": rs.s.error, "events": rs.s.n_events, **rs.s.roles()}
        return '{"type":"state",' + dumps(snap)[1:]

    def _publish(self, now: float, force_sid: str | None = None) -> None:
        for rs in self.sessions.values():
            if rs.pub_rate <= 0:
                continue
            period = 1.0 / rs.pub_rate
            scheduled = rs.dirty and now >= rs.next_pub
            idle = rs.paused and now - rs.last_pub_wall >= IDLE_FRAME_S
            # Forced: a command's effect (paused, or the GNC's answer to it) goes out at once, to every
            # watcher; it takes the place of a scheduled frame due within half a period.
            force = rs.s.id == force_sid or rs.prompt_ready
            if not (scheduled or idle or force):
                continue
            self.out_frames.append((rs.s.id, now, self._frame(rs, now), rs.pub_rate, force, rs.s.sim.step_count))
            rs.dirty = rs.prompt_ready = False
            rs.last_pub_wall = now
            if now >= rs.next_pub - 0.5 * period:
                rs.next_pub += period
                if rs.next_pub < now - period:       # fell behind (paused, idle): restart the schedule
                    rs.next_pub = now + period
        if self.out_frames:
            event(self.conn, "frames", self.out_frames)
            self.out_frames = []

    def _send_stats(self, now: float) -> None:
        self.next_stats = now + STATS_PERIOD_S
        event(self.conn, "stats", {
            "index": self.index, "sessions": len(self.sessions), "steps": self.steps, "overruns": self.overruns,
            "buckets": list(self.buckets), "lat_sum": self.lat_sum, "lat_count": self.lat_count,
            "lat_max": self.lat_max, "cpu": time.process_time(), "wall": now,
            "session_steps": {sid: rs.s.sim.step_count for sid, rs in self.sessions.items()}})
        self.lat_max = 0.0

    # ------------------------------------------------------------------ requests
    def _get(self, sid: str) -> RunningSession:
        rs = self.sessions.get(sid)
        if rs is None:
            raise CommandError(404, f"session: no session {sid!r}")
        return rs

    def op_stop(self) -> None:
        self.running = False

    def op_create(self, sid: str, scenario: str, seed: int, twin: dict | None = None,
                  deadline: float | None = None, exercise: dict | None = None, trainee: str | None = None) -> dict:
        if deadline is not None and time.monotonic() > deadline:
            raise CommandError(504, f"create: session {sid} reached the worker after the web process stopped "
                                    "waiting for it; not created")
        try:
            session = Session(sid, scenario, seed, self.use_dp, twin, exercise, trainee)
        except ConfigError as err:
            raise CommandError(422, f"scenario: {err}") from None
        now = self.clock()
        rs = RunningSession(session, now)
        self._add(rs)
        return rs.info(now)

    def op_restore(self, sid: str, head: dict, checkpoint: dict | None, events: list, until_step: int,
                   paused: bool, speed: float, n_events: int, holder: str = "trainee") -> dict:
        """A session of a failed worker: from its checkpoint (or its seed), its log since replayed to
        `until_step`, bit for bit (server/replay.py), beating meanwhile so this worker is not taken for hung."""
        from server.replay import run_to
        session = Session.restore(sid, head, checkpoint["blob"] if checkpoint else None, n_events)
        error = next((e["result"].get("error") for e in events if e["command"].get("type") == "error"), None)
        if error is not None:     # it had stopped on an error: up to that step, and stopped again
            until_step = min(until_step, max(e["step"] for e in events if e["command"].get("type") == "error"))
        run_to(session.sim, session.dp, session.dp_reason, events, until_step, tick=self._beat)
        for e in events:          # what was only recorded since the checkpoint: acknowledgements, control
            if e["command"].get("type") in LOG_ONLY and e["result"].get("ok", True):
                session.restore_record(e["command"], e["result"].get("value") or {})
        session.holder = holder   # the web process's word: it refuses the trainee's commands by it
        now = self.clock()
        rs = RunningSession(session, now)
        rs.paused = paused or error is not None
        rs.speed = speed
        rs.anchor(now)
        session.error = error
        self._add(rs)
        return rs.info(now)

    def op_delete(self, sid: str) -> dict:
        self._get(sid)
        del self.sessions[sid]
        return {"deleted": sid}

    def op_rate(self, sid: str, rate: float) -> None:
        rs = self.sessions.get(sid)
        if rs is None:
            return
        first = rs.pub_rate <= 0 < rate
        rs.pub_rate = rate
        if first:          # a new watcher gets a frame at once, even when paused
            rs.next_pub = self.clock()
            rs.dirty = True

    def op_state(self, sid: str) -> tuple[str, int]:
        rs = self._get(sid)
        return self._frame(rs, self.clock()), rs.s.sim.step_count

    def op_gains(self, sid: str) -> dict:
        rs = self._get(sid)
        dp = rs.s.dp
        if dp is None:
            raise CommandError(503, f"gains: not available: {rs.s.dp_reason}")
        return _jsonable({"values": dp.gains(), "schema": dp.gain_schema(), "presets": list(dp.presets())})

    def op_twin_log(self, sid: str, every_s: float = 0.1) -> dict:
        from server.twin import twin_log
        return twin_log(self._get(sid).s, every_s)

    def op_summary(self) -> dict:
        now = self.clock()
        return {sid: rs.info(now) for sid, rs in self.sessions.items()}

    def op_command(self, sid: str, cmd: dict, by: str = "trainee") -> dict:
        """One command; `by` (trainee or instructor: the web process checked the token) is recorded with an
        acknowledgement and a handover, and a trainee's command counts as the last operator action."""
        rs = self._get(sid)
        kind = cmd["type"]
        now = self.clock()
        if kind in LOG_ONLY:
            result: Any = rs.s.record(cmd, by)
        elif kind == "pause":
            rs.paused = True
            result = {"paused": True}
            rs.s.log_realtime(cmd, result)
        elif kind == "resume":
            if rs.s.error:
                raise CommandError(409, f"resume: the session stopped on an error: {rs.s.error}")
            if rs.paused:
                rs.paused = False
                rs.anchor(now)
            result = {"paused": False}
            rs.s.log_realtime(cmd, result)
        elif kind == "speed":
            rs.speed = float(cmd["factor"])
            rs.anchor(now)
            result = {"speed": rs.speed}
            rs.s.log_realtime(cmd, result)
        elif kind == "step":
            if not rs.paused:
                raise CommandError(409, "step: pause the session first (single steps are for a paused session)")
            if rs.s.error:
                raise CommandError(409, f"step: the session stopped on an error: {rs.s.error}")
            rs.s.log_realtime(cmd, {"from": rs.s.sim.step_count})
            for _ in range(cmd["n"]):
                if not self._step(rs):
                    break
            self._checkpoint_if_due(rs)
            result = {"step": rs.s.sim.step_count, "t": rs.s.sim.t}
        else:
            result = rs.s.apply(cmd)
            rs.prompt = not rs.paused
        rs.s.operator_action(cmd, by)
        rs.dirty = True
        if rs.paused:
            self._publish(self.clock(), force_sid=sid)
        return {"result": result, "step": rs.s.sim.step_count, "t": rs.s.sim.t, "mode": rs.s.mode}


def worker_main(conn, index: int = 0, use_dp: bool = True, log_level: str = "INFO") -> None:
    """Entry point of a worker process."""
    import signal
    # The web process owns Ctrl-C and SIGTERM and stops us; we also stop when its pipe closes.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    logging.basicConfig(level=log_level, format=f"%(levelname)s worker{index}: %(message)s")
    try:
        Host(conn, index, use_dp).run()
    except (EOFError, OSError, BrokenPipeError):
        pass
    finally:
        conn.close()
