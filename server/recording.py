"""Recorded sessions (server/store.py): replay frames, the debrief, export and import.

A frame of a recording is recomputed, never stored: from the nearest checkpoint at or before the step
(the worker's, stored with the recording, or one made here on an earlier replay), the logged commands
are re-applied at their step indices (server/replay.py run_to), so it is the live run's frame bit for
bit. A cursor per recording keeps the replayed state, so playing on costs only the steps between two
frames; a seek costs at most CHECKPOINT_STEPS steps (~0.3 ms each) and one unpickling. All of it runs
in the replay process (`Replays.start_process`: one spawned process, so a long debrief never holds the web
process's GIL) and there in one thread (so the cursors need no lock); without it (thread workers, tests), in
one thread of the web process (REPLAY_THREADS), never in the event loop's.

The debrief replays the whole session once (the same code) and follows, each step: the time in each
mode, the position and heading deviation from the setpoint and the time beyond the warning and alarm
limits, the alarms (the DP system's list and the console's checks of alarms.js: deviation, tripped
thrusters, stuck rudders) with the operator's reaction (acknowledgement; the first related command after the
onset, `related`),
the energy at model and full scale (Froude, sim/twin.py froude_factors) and the exercise's objectives
(sim/exercise.py Progress). The result is kept in the `results` table until the recording grows.

Export: one JSON file {"format": FORMAT, "version": 1, "session": {...}, "events": [...]}: no pickles
(a checkpoint from another server would be code to run), so an imported recording makes its own
checkpoints on its first replay.
"""
from __future__ import annotations

import asyncio
import hashlib
import io
import math
import pickle
import secrets
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import cloudpickle
import orjson
from sqlalchemy import func, select

from server import store as S
from server.commands import NOT_SIMULATION
from server.errors import CommandError
from server.host import CHECKPOINT_STEPS
from server.replay import run_to, start
from server.session import _jsonable, _setpoint_of

FORMAT = "dpconsole-recording"
FORMAT_VERSION = 1
CURSORS = 4                   # recordings whose replayed state is kept
MAX_FRAMES = 200              # frames per request
MAX_IMPORT_EVENTS = 1_000_000
DEFAULT_LIMITS = {"warn_m": 0.15, "alarm_m": 0.3, "heading_warn_deg": 5.0, "heading_alarm_deg": 10.0}
AUTO_MODES = ("auto_position", "auto_heading", "joystick_heading")
REPLAY_THREADS = 1
# A reaction to an alarm is a command that acts on the vessel or the DP system. The environment, faults and
# messages are what the instructor or the exercise does to the trainee; pause, step and speed only decide
# when steps run; an acknowledgement is timed on its own (ack_t).
REACTIONS = frozenset({"mode", "setpoint", "gains", "preset", "allocation", "joystick", "actuators", "sensor",
                       "thruster"})


def related(alarm_key: str) -> frozenset:
    """The commands that count as the operator's reaction to the alarm `alarm_key`: a thruster's trip or
    stuck rudder is not answered by a sensor command."""
    if alarm_key.startswith(("trip-", "stuck-")):
        return REACTIONS - {"sensor"}
    return REACTIONS
# The body of POST /api/recordings/import in the OpenAPI schema (server/app.py honest_openapi adds it).
RECORDING_FILE_SCHEMA = {
    "type": "object", "description": "a file of GET /api/recordings/{sid}/export",
    "required": ["format", "version", "session", "events"],
    "properties": {"format": {"const": FORMAT}, "version": {"const": FORMAT_VERSION},
                   "session": {"type": "object"}, "events": {"type": "array", "minItems": 1}}}
FRAMES_BUDGET_S = 2.0         # a frames request stops after this long with the frames it has (the view asks again)
DEBRIEF_BUDGET_S = 4.0        # a debrief request computes this long at most; {complete: false} until it is done
CHECKPOINT_COMMANDS = 100     # a checkpoint of our own after this many re-applied commands (gain sets cost ms each)


class Recording:
    """A recording's rows, loaded once and extended as a live session's log grows."""

    def __init__(self, row: dict, events: list[dict], checkpoints: list[tuple[int, int]]):
        self.row = row
        self.id = row["id"]
        self.head = orjson.loads(row["head"])
        self.events = events                # every entry, index = position
        self.checkpoints = checkpoints      # [(step, events)] sorted
        self.lock = threading.Lock()

    @property
    def dt(self) -> float:
        return float(self.row.get("dt") or 0.02)


class Cursor:
    def __init__(self, sim, dp, reason: str, ev_i: int):
        self.sim, self.dp, self.reason, self.ev_i = sim, dp, reason, ev_i

    @property
    def step(self) -> int:
        return self.sim.step_count


class Replays:
    def __init__(self, recorder: S.Recorder, engine=None):
        self.rc = recorder
        self.db = recorder.db
        self.engine = engine
        self.pool = ThreadPoolExecutor(REPLAY_THREADS, thread_name_prefix="replay")
        self._recs: OrderedDict[str, Recording] = OrderedDict()
        self._cursors: OrderedDict[str, Cursor] = OrderedDict()
        self._debriefs: OrderedDict[str, DebriefRun] = OrderedDict()
        self.live: dict[str, int | None] = {}
        self.proc = None                  # ProcessPoolExecutor of the replay process (start_process)
        self._lock = threading.Lock()

    def close(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        if self.proc is not None:
            self.proc.shutdown(wait=False, cancel_futures=True)

    async def run(self, fn, *args):
        return await asyncio.get_running_loop().run_in_executor(self.pool, fn, *args)

    def start_process(self) -> None:
        """Replay in a process of its own: a long debrief or seek then never holds this process's GIL (the
        event loop's frames and commands of every live session)."""
        import multiprocessing as mp
        import os
        from concurrent.futures import ProcessPoolExecutor
        self.proc = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=_child_init,
                                        initargs=(self.rc.url, os.getpid()))
        self.proc.submit(_child_call, "ping", "", None)      # its imports now, not on the first request

    async def compute(self, op: str, sid: str, *args) -> Any:
        """op (frame, frames, debrief, debrief_csv, export, import) in the replay process (or this process's
        replay thread without one); the answer as JSON bytes (text for the CSV)."""
        live = self.live_step(sid) if sid else None
        loop = asyncio.get_running_loop()
        if self.proc is not None:
            return await loop.run_in_executor(self.proc, _child_call, op, sid, live, *args)
        return await loop.run_in_executor(self.pool, _do, self, op, sid, *args)

    # ------------------------------------------------------------------ listing
    def live_step(self, sid: str) -> int | None:
        if sid in self.live:                       # the replay process: told by the web process with each call
            return self.live[sid]
        rec = self.engine.sessions.get(sid) if self.engine is not None else None
        return rec.step if rec is not None else None

    def _summary(self, row: dict) -> dict:
        live = self.live_step(row["id"])
        last = max(int(row["last_step"] or 0), live or 0)
        dt = float(row.get("dt") or 0.02)
        return {"id": row["id"], "scenario": row["scenario"], "seed": row["seed"], "vessel": row.get("vessel"),
                "exercise": row.get("exercise"), "trainee": row.get("trainee"), "started_at": row["started_at"],
                "ended_at": row.get("ended_at"), "end_reason": row.get("end_reason"), "origin": row.get("origin"),
                "running": live is not None and row.get("ended_at") is None, "last_step": last, "dt": dt,
                "duration_s": last * dt, "twin": orjson.loads(row["twin"]) if row.get("twin") else None}

    def list(self, offset: int, limit: int) -> tuple[list[dict], int]:
        with self.db.connect() as conn:
            total = conn.execute(select(func.count()).select_from(S.sessions)).scalar()
            rows = conn.execute(S.sessions.select().order_by(S.sessions.c.started_at.desc())
                                .offset(offset).limit(limit)).mappings().all()
        return [self._summary({str(k): v for k, v in r.items()}) for r in rows], total

    def row(self, sid: str) -> dict:
        with self.db.connect() as conn:
            r = conn.execute(S.sessions.select().where(S.sessions.c.id == sid)).mappings().first()
        if r is None:
            raise CommandError(404, f"recording: no recorded session {sid!r}")
        return {str(k): v for k, v in r.items()}

    def info(self, sid: str) -> dict:
        row = self.row(sid)
        out = self._summary(row)
        with self.db.connect() as conn:
            out["events"] = conn.execute(select(func.count()).select_from(S.events)
                                         .where(S.events.c.session_id == sid)).scalar()
            out["checkpoints"] = conn.execute(select(func.count()).select_from(S.checkpoints)
                                              .where(S.checkpoints.c.session_id == sid)).scalar()
        return out

    def may_read(self, row: dict, token: str | None, instructor: bool) -> bool:
        if instructor:
            return True
        return token is not None and row.get("token_hash") is not None and secrets.compare_digest(
            hashlib.sha256(token.encode()).hexdigest(), row["token_hash"])

    # ------------------------------------------------------------------ loading
    def _load(self, sid: str) -> Recording:
        with self._lock:
            rec = self._recs.get(sid)
            if rec is not None:
                self._recs.move_to_end(sid)
        if rec is None:
            row = self.row(sid)
            rec = Recording(row, [], [])
            with self._lock:
                self._recs[sid] = rec
                while len(self._recs) > CURSORS * 2:
                    self._recs.popitem(last=False)
        self._refresh(rec)
        return rec

    def _refresh(self, rec: Recording) -> None:
        """The entries and checkpoints added since the recording was loaded (a live session's)."""
        with self.db.connect() as conn:
            new = conn.execute(select(S.events.c.idx, S.events.c.entry).where(
                S.events.c.session_id == rec.id, S.events.c.idx >= len(rec.events)).order_by(S.events.c.idx)).all()
            cks = conn.execute(select(S.checkpoints.c.step, S.checkpoints.c.events).where(
                S.checkpoints.c.session_id == rec.id).order_by(S.checkpoints.c.step)).all()
            last = conn.execute(select(S.sessions.c.last_step, S.sessions.c.ended_at)
                                .where(S.sessions.c.id == rec.id)).first()
        with rec.lock:
            for idx, entry in new:
                if idx != len(rec.events):       # a gap (a failed write): replay only what is contiguous
                    break
                rec.events.append(orjson.loads(entry))
            rec.checkpoints = [(int(s), int(e)) for s, e in cks]
            if last is not None:
                rec.row["last_step"], rec.row["ended_at"] = last[0], last[1]

    def last_step(self, rec: Recording) -> int:
        live = self.live_step(rec.id)
        evs = max((S.entry_end(e) for e in rec.events), default=0)
        return max(int(rec.row.get("last_step") or 0), live or 0, evs)

    def _blob(self, sid: str, step: int) -> bytes:
        with self.db.connect() as conn:
            return conn.execute(select(S.checkpoints.c.blob).where(S.checkpoints.c.session_id == sid,
                                                                   S.checkpoints.c.step == step)).scalar()

    # ------------------------------------------------------------------ frames
    def _cursor_at(self, rec: Recording, step: int) -> Cursor:
        """The replayed state at `step` (all logged commands of steps <= step applied)."""
        cur = self._cursors.get(rec.id)
        ck = max((c for c in rec.checkpoints if c[0] <= step and c[1] <= len(rec.events)), default=None)
        if cur is None or cur.step > step or (ck is not None and ck[0] > cur.step):
            if ck is not None:
                sim, dp, reason = pickle.loads(self._blob(rec.id, ck[0]))
                cur = Cursor(sim, dp, reason, ck[1])
            else:
                sim, dp, reason = start(rec.head)
                cur = Cursor(sim, dp, reason, 1)
            self._cursors[rec.id] = cur
            while len(self._cursors) > CURSORS:
                self._cursors.popitem(last=False)
        self._cursors.move_to_end(rec.id)
        limit = self.last_step(rec)
        while cur.step < step:
            # Our own checkpoint at every multiple of CHECKPOINT_STEPS that has none within that many steps
            # before it (an imported recording has none), strictly before the live end (a command may still come
            # at that step).
            nxt = min(step, (cur.step // CHECKPOINT_STEPS + 1) * CHECKPOINT_STEPS)
            i0 = cur.ev_i
            self._advance(rec, cur, nxt)
            many = cur.ev_i - max([i0] + [c[1] for c in rec.checkpoints if c[0] <= cur.step]) >= CHECKPOINT_COMMANDS
            if nxt < limit and (many or nxt % CHECKPOINT_STEPS == 0 and not any(
                    nxt - CHECKPOINT_STEPS < c[0] <= nxt for c in rec.checkpoints)):
                self._save_checkpoint(rec, cur)
        if cur.step == step:
            self._advance(rec, cur, step)      # the commands of this very step
        return cur

    def _advance(self, rec: Recording, cur: Cursor, step: int, tick=None) -> None:
        j = cur.ev_i
        evs = rec.events
        while j < len(evs) and evs[j]["step"] <= step:
            j += 1
        run_to(cur.sim, cur.dp, cur.reason, evs[cur.ev_i:j], step, tick=tick)
        cur.ev_i = j

    def _save_checkpoint(self, rec: Recording, cur: Cursor) -> None:
        blob = cloudpickle.dumps((cur.sim, cur.dp, cur.reason), protocol=pickle.HIGHEST_PROTOCOL)
        with rec.lock:
            rec.checkpoints = sorted(rec.checkpoints + [(cur.step, cur.ev_i)])
        self.rc.checkpoint(rec.id, cur.step, cur.ev_i, blob, source="replay")

    def _frame(self, rec: Recording, cur: Cursor) -> dict:
        snap = cur.sim.snapshot()
        acks, last_action, holder = {}, None, "trainee"
        for e in rec.events[1:cur.ev_i]:
            c = e["command"]
            if not e["result"].get("ok", True):
                continue
            if c["type"] == "ack":
                v = e["result"].get("value") or {}
                acks[c["key"]] = {k: v.get(k) for k in ("t", "by", "text")}
            elif c["type"] == "control":
                holder = c["holder"]
            elif c["type"] not in ("ack", "subscribe"):
                last_action = {"t": e["t"], "type": c["type"]}
        snap["session"] = {"id": rec.id, "replay": True, "paused": True, "speed": 1.0, "behind_s": 0.0,
                           "error": None, "events": cur.ev_i, "holder": holder, "trainee": rec.row.get("trainee"),
                           "acks": acks, "last_action": last_action}
        return _jsonable(snap)

    def frame(self, sid: str, step: int) -> dict:
        rec = self._load(sid)
        step = min(step, self.last_step(rec))
        return self._frame(rec, self._cursor_at(rec, step))

    def frames(self, sid: str, step: int, count: int, stride: int) -> dict:
        rec = self._load(sid)
        last = self.last_step(rec)
        out = []
        s = min(step, last)
        end = time.monotonic() + FRAMES_BUDGET_S
        for _ in range(count):
            out.append(self._frame(rec, self._cursor_at(rec, s)))
            if s >= last or time.monotonic() > end:      # fewer frames rather than a late answer
                break
            s = min(last, s + stride)
        return {"last_step": last, "dt": rec.dt, "frames": out}

    # ------------------------------------------------------------------ debrief
    def debrief(self, sid: str, budget: float = DEBRIEF_BUDGET_S) -> dict:
        rec = self._load(sid)
        last = self.last_step(rec)
        with self.db.connect() as conn:
            r = conn.execute(select(S.results.c.n_events, S.results.c.last_step, S.results.c.data)
                             .where(S.results.c.session_id == sid)).first()
        if r is not None and r[0] == len(rec.events) and r[1] == last:
            return orjson.loads(r[2])
        run = self._debriefs.get(sid)
        if run is None or run.step > last:
            run = DebriefRun(rec, debrief_limits(rec.head))
        self._debriefs[sid] = run
        self._debriefs.move_to_end(sid)
        while len(self._debriefs) > CURSORS:
            self._debriefs.popitem(last=False)
        end = time.monotonic() + budget
        while run.step < last and time.monotonic() < end:
            run.advance(rec.events, min(last, run.step + 250))
        out = run.result(rec)
        out["complete"] = run.step >= last
        out["progress"] = run.step / last if last else 1.0
        if not out["complete"]:            # asked again, it goes on from here
            return out
        data = orjson.dumps(out).decode()
        alarm_rows = [{"session_id": sid, "idx": i, "key": a["key"][:200], "severity": a["severity"],
                       "text": a["text"], "t_on": a["t_on"], "t_off": a["t_off"], "ack_t": a["ack_t"],
                       "reaction_s": a["reaction_s"]} for i, a in enumerate(out["alarms"])]
        n = len(rec.events)

        def save(conn, sid=sid, n=n, data=data, rows=alarm_rows):
            conn.execute(S.results.delete().where(S.results.c.session_id == sid))
            conn.execute(S.results.insert().values(session_id=sid, n_events=n, last_step=last, data=data,
                                                   computed_at=time.time()))
            conn.execute(S.alarms.delete().where(S.alarms.c.session_id == sid))
            if rows:
                conn.execute(S.alarms.insert(), rows)
        self.rc.call(save)
        return out

    # ------------------------------------------------------------------ export / import
    def export(self, sid: str) -> bytes:
        rec = self._load(sid)
        row = {k: v for k, v in rec.row.items() if k not in ("token_hash", "head", "twin")}
        row["head"] = rec.head
        row["twin"] = orjson.loads(rec.row["twin"]) if rec.row.get("twin") else None
        row["last_step"] = self.last_step(rec)
        body = {"format": FORMAT, "version": FORMAT_VERSION, "exported_at": time.time(), "session": row,
                "events": rec.events}
        return orjson.dumps(body, option=orjson.OPT_INDENT_2)

    def import_(self, data: bytes, name: str = "") -> dict:
        """Check a file of export() thoroughly, then store it under a new id in one transaction."""
        doc = parse_export(data)
        s, evs = doc["session"], doc["events"]
        # Replay its start and its first commands here: a file this code cannot replay is refused now.
        try:
            sim, dp, reason = start(s["head"])
            probe = [e for e in evs[1:] if e["step"] <= 0]
            run_to(sim, dp, reason, probe, 0)
        except CommandError as err:
            raise CommandError(422, f"file: the recording does not replay here: {err.message}") from None
        except Exception as err:
            raise CommandError(422, f"file: the recording does not replay here: {type(err).__name__}: {err}") from None
        sid = "i" + secrets.token_hex(4)
        row = {"id": sid, "scenario": s["scenario"], "seed": int(s["seed"]), "exercise": s.get("exercise"),
               "trainee": s.get("trainee"), "head": orjson.dumps(s["head"]).decode(),
               "started_at": float(s.get("started_at") or time.time()), "ended_at": float(s.get("ended_at") or
                                                                                           time.time()),
               "vessel": s.get("vessel"), "twin": orjson.dumps(s["twin"]).decode() if s.get("twin") else None,
               "token_hash": None, "end_reason": s.get("end_reason") or "imported",
               "origin": f"import: {name[:150]} (was {s.get('id')})", "last_step": int(s.get("last_step") or 0),
               "seen_at": None, "dt": float(s.get("dt") or sim.dt)}
        rows = [{"session_id": sid, "idx": i, "step": int(e["step"]), "t": float(e["t"]),
                 "type": str(e["command"].get("type"))[:32], "ok": bool(e["result"].get("ok", True)),
                 "entry": orjson.dumps(e).decode()} for i, e in enumerate(evs)]
        with self.db.begin() as conn:           # all or nothing
            conn.execute(S.sessions.insert().values(**row))
            for k in range(0, len(rows), 5000):
                conn.execute(S.events.insert(), rows[k:k + 5000])
        return self._summary(row)


def parse_export(data: bytes) -> dict:
    """The checked contents of an export file, or a CommandError 422 saying what is wrong."""
    try:
        doc = orjson.loads(data)
    except orjson.JSONDecodeError as err:
        raise CommandError(422, f"file: not a recording (not JSON: {err})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CommandError(422, f"file: not a recording of this console (format must be {FORMAT!r})")
    if doc.get("version") != FORMAT_VERSION:
        raise CommandError(422, f"version: recording format version {doc.get('version')!r} is not supported "
                                f"(allowed: {FORMAT_VERSION})")
    s, evs = doc.get("session"), doc.get("events")
    if not isinstance(s, dict) or not isinstance(evs, list) or not evs:
        raise CommandError(422, "file: a recording needs a session object and a non-empty events list")
    if len(evs) > MAX_IMPORT_EVENTS:
        raise CommandError(413, f"events: {len(evs)} entries is over the limit (allowed range [1, "
                                f"{MAX_IMPORT_EVENTS}])")
    for k, typ in (("scenario", str), ("seed", int), ("head", dict)):
        if not isinstance(s.get(k), typ) or isinstance(s.get(k), bool):
            raise CommandError(422, f"session.{k}: missing or not a {typ.__name__}")
    if s["head"].get("type") != "session" or s["head"].get("scenario") != s["scenario"] or \
            s["head"].get("seed") != s["seed"]:
        raise CommandError(422, "session.head: must be the session's creation entry, with its scenario and seed")
    for k in ("last_step", "started_at", "ended_at", "dt"):
        v = s.get(k)
        if v is not None and (not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v) or v < 0):
            raise CommandError(422, f"session.{k}: must be a finite number >= 0")
    prev = -1
    for i, e in enumerate(evs):
        if not (isinstance(e, dict) and isinstance(e.get("step"), int) and not isinstance(e.get("step"), bool)
                and isinstance(e.get("t"), int | float) and isinstance(e.get("command"), dict)
                and isinstance(e.get("result"), dict) and isinstance(e["command"].get("type"), str)):
            raise CommandError(422, f"events.{i}: an entry is {{step: int, t: number, command: {{type, ...}}, "
                                    "result: {...}}")
        if not math.isfinite(e["t"]) or e["step"] < 0 or e["step"] < prev:
            raise CommandError(422, f"events.{i}: steps must be >= 0 and must not decrease, t finite")
        prev = e["step"]
    if evs[0]["command"] != s["head"]:
        raise CommandError(422, "events.0: must be the head entry (the session's creation)")
    return doc


_CHILD: Replays | None = None


def _child_init(url: str, parent: int) -> None:
    global _CHILD
    import os
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the web process stops it

    def orphaned(parent: int) -> None:                 # a SIGKILLed web process cannot: go with it
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)
    threading.Thread(target=orphaned, args=(parent,), name="parent-watch", daemon=True).start()
    _CHILD = Replays(S.Recorder(url))


def _child_call(op: str, sid: str, live: int | None, *args):
    if op == "ping":
        return None
    _CHILD.live = {sid: live} if sid else {}
    return _do(_CHILD, op, sid, *args)


def _do(rp: Replays, op: str, sid: str, *args):
    if op == "import":
        return orjson.dumps(rp.import_(*args))
    if op == "debrief_csv":
        return debrief_csv(rp.debrief(sid))
    if op == "export":
        return rp.export(sid)
    out = {"frame": rp.frame, "frames": rp.frames, "debrief": rp.debrief}[op](sid, *args)
    return orjson.dumps(out, option=orjson.OPT_SERIALIZE_NUMPY)


def debrief_limits(head: dict) -> dict:
    """The warning and alarm limits a session is judged by: its exercise's (sim/exercise.py objectives: the alarm
    at the limit, the warning at half of it), else the console's defaults (web/js/operator.js limits)."""
    lim = dict(DEFAULT_LIMITS)
    o = (head.get("exercise") or {}).get("objectives") or {}
    if o.get("alarm_radius_m"):
        lim["alarm_m"], lim["warn_m"] = float(o["alarm_radius_m"]), float(o["alarm_radius_m"]) / 2
    if o.get("heading_limit_deg"):
        h = float(o["heading_limit_deg"])
        lim["heading_alarm_deg"], lim["heading_warn_deg"] = h, h / 2
    return lim


class DebriefRun:
    """One replay of a recording from its seed, followed step by step (see the module doc); `advance` goes on
    from where it stopped, so a running session's debrief costs only the steps since the last one."""

    def __init__(self, rec: Recording, lim: dict):
        self.lim = lim
        self.sim, self.dp, self.reason = start(rec.head)
        self.sim_a = getattr(self.sim, "a", self.sim)            # a twin is judged on run A
        self.dp_a = self.dp.both[0] if hasattr(self.dp, "both") else self.dp
        self.progress = None
        if rec.head.get("exercise") is not None:
            from sim.exercise import Progress
            self.progress = Progress(rec.head["exercise"])
        self.j = 1
        self.mode_time: dict[str, float] = {}
        self.max_dev = self.max_hdg = 0.0
        self.t_max_dev = self.t_max_hdg = None
        self.beyond = {"warn_m": 0.0, "alarm_m": 0.0, "heading_warn_deg": 0.0, "heading_alarm_deg": 0.0}
        self.active: dict[str, dict] = {}
        self.alarm_log: list[dict] = []
        self.trace: list[list] = []
        self.every = max(1, round(1.0 / self.sim_a.dt))        # the plots: one sample per simulated second
        self.names = list(self.sim_a.snapshot()["actuators"])

    @property
    def step(self) -> int:
        return self.sim.step_count

    def advance(self, evs: list[dict], last: int) -> None:
        sim, sim_a, dp_a, lim, dt = self.sim, self.sim_a, self.dp_a, self.lim, self.sim_a.dt
        while True:
            k = self.j
            while k < len(evs) and evs[k]["step"] <= sim.step_count:
                k += 1
            if k > self.j:
                run_to(sim, self.dp, self.reason, evs[self.j:k], sim.step_count)
                for e in evs[self.j:k]:       # as Session.operator_action: an accepted command, not an ack
                    if self.progress is not None and e["result"].get("ok", True) and \
                            e["command"]["type"] not in ("ack", "subscribe", "control", "message"):
                        self.progress.command(e["t"])
                self.j = k
            if sim.step_count >= last:
                return
            sim.step()
            t = sim_a.t
            mode = getattr(dp_a, "mode", "standby") if dp_a is not None else "standby"
            self.mode_time[mode] = self.mode_time.get(mode, 0.0) + dt
            sp = _setpoint_of(dp_a) if dp_a is not None else None
            dev = hdg = None
            current: dict[str, tuple[str, str]] = {}
            if sp is not None and mode in AUTO_MODES:
                x = sim_a.x
                if mode == "auto_position":
                    dev = math.hypot(x[0] - sp[0], x[1] - sp[1])
                    if dev > self.max_dev:
                        self.max_dev, self.t_max_dev = dev, t
                    if dev > lim["warn_m"]:
                        self.beyond["warn_m"] += dt
                    if dev > lim["alarm_m"]:
                        self.beyond["alarm_m"] += dt
                        current["pos-dev"] = ("alarm", f"Position deviation over {lim['alarm_m']:g} m")
                    elif dev > lim["warn_m"]:
                        current["pos-dev"] = ("warning", f"Position deviation over {lim['warn_m']:g} m")
                hdg = abs(math.degrees((x[2] - sp[2] + math.pi) % (2 * math.pi) - math.pi))
                if hdg > self.max_hdg:
                    self.max_hdg, self.t_max_hdg = hdg, t
                if hdg > lim["heading_warn_deg"]:
                    self.beyond["heading_warn_deg"] += dt
                if hdg > lim["heading_alarm_deg"]:
                    self.beyond["heading_alarm_deg"] += dt
                    current["hdg-dev"] = ("alarm", f"Heading deviation over {lim['heading_alarm_deg']:g}°")
                elif hdg > lim["heading_warn_deg"]:
                    current["hdg-dev"] = ("warning", f"Heading deviation over {lim['heading_warn_deg']:g}°")
            if self.progress is not None and dp_a is not None:
                self.progress.after_step(t, sim_a.x, sp, mode)
            acts = sim_a.actuators
            tripped, stuck = acts.tripped, acts.rudder_stuck
            for i, name in enumerate(self.names):
                if tripped[i]:
                    current[f"trip-{name}"] = ("alarm", f"{name.capitalize()} thruster tripped")
                if i in acts.rudders and stuck[acts.rudders.index(i)]:
                    current[f"stuck-{name}"] = ("alarm", f"{name.capitalize()} rudder stuck")
            for a in (getattr(dp_a, "alarms", None) or []):
                current[f"gnc:{a}"] = ("warning", a)
            for key, (sev, txt) in current.items():
                if key not in self.active:
                    self.active[key] = {"key": key, "severity": sev, "text": txt, "t_on": t, "t_off": None,
                                        "ack_t": None, "reaction_s": None, "reaction": None}
                    self.alarm_log.append(self.active[key])
                elif sev == "alarm" and self.active[key]["severity"] != "alarm":
                    self.active[key]["severity"], self.active[key]["text"] = sev, txt
            for key in [k2 for k2 in self.active if k2 not in current]:
                self.active.pop(key)["t_off"] = t
            if sim.step_count % self.every == 0:
                self.trace.append([round(t, 3), dev, hdg, float(sum(sim_a.energy)), mode])

    def result(self, rec: Recording) -> dict:
        from sim.twin import froude_factors
        evs, sim_a = rec.events, self.sim_a
        cmd_times = [(e["t"], e["command"]["type"], e["command"].get("key")) for e in evs[1:]
                     if e["result"].get("ok", True) and e["command"]["type"] != "subscribe"]
        # The operator's reactions: the acknowledgement of the alarm's key, the first related command after
        # its onset (`related`).
        alarms = []
        for a0 in self.alarm_log:
            a = dict(a0)
            a["ack_t"] = next((ct for ct, kind, key in cmd_times if kind == "ack" and key == a["key"]
                               and ct >= a["t_on"]), None)
            rel = related(a["key"])
            first = next(((ct, kind) for ct, kind, _ in cmd_times if kind in rel and ct >= a["t_on"]), None)
            if first is not None:
                a["reaction_s"], a["reaction"] = first[0] - a["t_on"], first[1]
            alarms.append(a)
        f = froude_factors(sim_a.vessel.scale)
        e_model = float(sum(sim_a.energy))
        report = self.progress.report(sim_a.t) if self.progress is not None else None
        b = self.beyond
        return {
            "id": rec.id, "scenario": rec.row["scenario"], "seed": rec.row["seed"],
            "trainee": rec.row.get("trainee"), "exercise": rec.row.get("exercise"),
            "started_at": rec.row.get("started_at"), "ended_at": rec.row.get("ended_at"), "duration_s": sim_a.t,
            "last_step": self.sim.step_count, "limits": self.lim, "mode_time_s": dict(self.mode_time),
            "max_position_dev_m": self.max_dev, "t_max_position_dev": self.t_max_dev,
            "max_heading_dev_deg": self.max_hdg, "t_max_heading_dev": self.t_max_hdg,
            "time_beyond_s": {"position_warning": b["warn_m"], "position_alarm": b["alarm_m"],
                              "heading_warning": b["heading_warn_deg"], "heading_alarm": b["heading_alarm_deg"]},
            "alarms": alarms,
            "energy": {"model_J": e_model, "model_Wh": e_model / 3600.0, "full_scale_J": e_model * f["energy"],
                       "full_scale_kWh": e_model * f["energy"] / 3.6e6, "scale": f["scale"],
                       "energy_factor": f["energy"], "power_factor": f["power"],
                       "full_scale_duration_s": sim_a.t * f["time"]},
            "objectives": report["objectives"] if report else [],
            "commands": len([e for e in evs[1:] if e["command"]["type"] not in NOT_SIMULATION]),
            "trace": {"columns": ["t", "position_dev_m", "heading_dev_deg", "energy_J", "mode"],
                      "rows": list(self.trace)},
        }


def compute_debrief(rec: Recording, last: int, lim: dict | None = None) -> dict:
    run = DebriefRun(rec, lim or debrief_limits(rec.head))
    run.advance(rec.events, last)
    return {**run.result(rec), "complete": True, "progress": 1.0}


def debrief_csv(d: dict) -> str:
    """The debrief as CSV: a summary block, the alarms, then the trace (one row per simulated second)."""
    import csv
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["session", d["id"], "scenario", d["scenario"], "seed", d["seed"], "trainee", d["trainee"] or "",
                "exercise", d["exercise"] or ""])
    if not d.get("complete", True):
        w.writerow(["complete", "false", "progress", f"{d['progress']:.3f}", "(ask again: the debrief goes on)"])
    w.writerow(["duration_s", f"{d['duration_s']:.2f}", "max_position_dev_m", f"{d['max_position_dev_m']:.4f}",
                "max_heading_dev_deg", f"{d['max_heading_dev_deg']:.3f}"])
    for k, v in d["time_beyond_s"].items():
        w.writerow([f"time_beyond_{k}_s", f"{v:.2f}"])
    for k, v in d["mode_time_s"].items():
        w.writerow([f"time_in_{k}_s", f"{v:.2f}"])
    e = d["energy"]
    w.writerow(["energy_model_Wh", f"{e['model_Wh']:.6f}", "energy_full_scale_kWh", f"{e['full_scale_kWh']:.4f}",
                "scale", e["scale"]])
    for o in d["objectives"]:
        w.writerow(["objective", o["key"], o["text"], o["value"], "met" if o["ok"] else
                    ("pending" if o["ok"] is None else "missed")])
    w.writerow([])
    w.writerow(["alarm", "severity", "t_on_s", "t_off_s", "ack_t_s", "reaction_s", "first_command"])
    for a in d["alarms"]:
        w.writerow([a["text"], a["severity"], a["t_on"], a["t_off"] if a["t_off"] is not None else "",
                    a["ack_t"] if a["ack_t"] is not None else "",
                    a["reaction_s"] if a["reaction_s"] is not None else "", a["reaction"] or ""])
    w.writerow([])
    w.writerow(d["trace"]["columns"])
    for r in d["trace"]["rows"]:
        w.writerow(["" if v is None else v for v in r])
    return buf.getvalue()

