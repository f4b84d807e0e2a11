"""The recording database: sessions, their event logs and checkpoints, alarms, gain presets and results.

SQLAlchemy 2 Core over SQLite in WAL mode by default (DATA_DIR/recordings.db, server/settings.py
--data-dir), or any database URL (--database-url postgresql+psycopg://...): the same statements run on
both. The schema is versioned (table `meta`, key schema_version); `open_store` upgrades an older file step
by step (UPGRADES), so a database of a previous version opens (docs/decisions.md "Recording database").

Durability (docs/decisions.md): the web process hands every log entry to `Recorder`, whose one writer
thread commits them in batches (group commit: one transaction, one fsync, for everything queued); a
command's answer is held back until the batch holding its entries is committed (Recorder.durable), so a
SIGKILL at any moment loses no acknowledged command. A failed write is logged, counted and shown in
/api/health; it never stops a session (the in-memory log and the worker checkpoints go on as before).
"""
from __future__ import annotations

import asyncio
import logging
import queue
import threading
import time
from pathlib import Path
from typing import Any

import orjson
from sqlalchemy import (
    BigInteger,
    Boolean,
    Column,
    Float,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
    create_engine,
    event,
    func,
    inspect,
    select,
    text,
)
from sqlalchemy.engine import Engine as SqlEngine

log = logging.getLogger("server.store")

SCHEMA_VERSION = 2
DB_FILE = "recordings.db"
BATCH_MAX = 5000            # queued writes per transaction at most
SEEN_PERIOD_S = 5.0         # how often a live session's last step is written (its end after a crash)

md = MetaData()
meta = Table("meta", md, Column("key", String(64), primary_key=True), Column("value", Text, nullable=False))
sessions = Table(
    "sessions", md,
    Column("id", String(64), primary_key=True),
    Column("scenario", String(200), nullable=False),
    Column("seed", BigInteger, nullable=False),
    Column("exercise", String(200)),
    Column("trainee", String(200)),
    Column("head", Text, nullable=False),            # the log's first entry's command (JSON)
    Column("started_at", Float, nullable=False),     # unix time
    Column("ended_at", Float),
    # v2
    Column("vessel", String(200)),
    Column("twin", Text),                            # JSON or NULL
    Column("token_hash", String(64)),                # sha256 of the control token: the trainee may replay it
    Column("end_reason", Text),
    Column("origin", String(200), nullable=False, server_default="live"),   # live, or "import: <file>"
    Column("last_step", BigInteger, nullable=False, server_default="0"),
    Column("seen_at", Float),
    Column("dt", Float),
)
events = Table(
    "events", md,
    Column("session_id", String(64), primary_key=True),
    Column("idx", Integer, primary_key=True),
    Column("step", BigInteger, nullable=False),
    Column("t", Float, nullable=False),
    Column("type", String(32), nullable=False),
    Column("entry", Text, nullable=False),           # the whole entry {step, t, command, result} (JSON)
    Column("ok", Boolean, nullable=False, server_default=text("true")),   # v2
)
checkpoints = Table(
    "checkpoints", md,
    Column("session_id", String(64), primary_key=True),
    Column("step", BigInteger, primary_key=True),
    Column("events", Integer, nullable=False),       # it covers log entries [0, events)
    Column("blob", LargeBinary, nullable=False),     # server/session.py Session.checkpoint (cloudpickle)
    Column("source", String(16), nullable=False),    # worker, or replay (made here, from the recording)
)
alarms = Table(
    "alarms", md,
    Column("session_id", String(64), primary_key=True),
    Column("idx", Integer, primary_key=True),
    Column("key", String(200), nullable=False),
    Column("severity", String(16), nullable=False),
    Column("text", Text, nullable=False),
    Column("t_on", Float, nullable=False),
    Column("t_off", Float),
    Column("ack_t", Float),
    Column("reaction_s", Float),
)
presets = Table(
    "presets", md,
    Column("name", String(200), primary_key=True),
    Column("data", Text, nullable=False),
    Column("updated_at", Float, nullable=False),
)
results = Table(
    "results", md,
    Column("session_id", String(64), primary_key=True),
    Column("n_events", Integer, nullable=False),
    Column("last_step", BigInteger, nullable=False),
    Column("data", Text, nullable=False),
    Column("computed_at", Float, nullable=False),
)

# Version 1, the first schema: sessions and their event logs only. Kept to test the upgrade (and to say
# what an old file holds); UPGRADES[v] takes a database from version v to v + 1.
V1_DDL = [
    "CREATE TABLE meta (key VARCHAR(64) PRIMARY KEY, value TEXT NOT NULL)",
    "CREATE TABLE sessions (id VARCHAR(64) PRIMARY KEY, scenario VARCHAR(200) NOT NULL, seed BIGINT NOT NULL, "
    "exercise VARCHAR(200), trainee VARCHAR(200), head TEXT NOT NULL, started_at FLOAT NOT NULL, ended_at FLOAT)",
    "CREATE TABLE events (session_id VARCHAR(64) NOT NULL, idx INTEGER NOT NULL, step BIGINT NOT NULL, "
    "t FLOAT NOT NULL, type VARCHAR(32) NOT NULL, entry TEXT NOT NULL, PRIMARY KEY (session_id, idx))",
    "INSERT INTO meta (key, value) VALUES ('schema_version', '1')",
]


def _upgrade_1_to_2(conn) -> None:
    for col in ("vessel VARCHAR(200)", "twin TEXT", "token_hash VARCHAR(64)", "end_reason TEXT",
                "origin VARCHAR(200) NOT NULL DEFAULT 'live'", "last_step BIGINT NOT NULL DEFAULT 0",
                "seen_at FLOAT", "dt FLOAT"):
        conn.execute(text(f"ALTER TABLE sessions ADD COLUMN {col}"))
    conn.execute(text("ALTER TABLE events ADD COLUMN ok BOOLEAN NOT NULL DEFAULT true"))
    # The old rows' flags and last steps, from what they hold.
    for sid, idx, entry in conn.execute(text("SELECT session_id, idx, entry FROM events")).all():
        e = orjson.loads(entry)
        if not e.get("result", {}).get("ok", True):
            conn.execute(events.update().where(events.c.session_id == sid, events.c.idx == idx).values(ok=False))
    for (sid,) in conn.execute(text("SELECT id FROM sessions")).all():
        last = conn.execute(select(func.max(events.c.step)).where(events.c.session_id == sid)).scalar() or 0
        conn.execute(sessions.update().where(sessions.c.id == sid).values(last_step=last))
    md.create_all(conn, tables=[checkpoints, alarms, presets, results])


UPGRADES = {1: _upgrade_1_to_2}


def entry_end(e: dict) -> int:
    """The last step an entry vouches for: a single-step command is logged where it starts, n steps before."""
    c = e["command"]
    if c.get("type") == "step" and e["result"].get("ok", True):
        return int(e["step"]) + int(c.get("n", 1))
    return int(e["step"])


class StoreError(RuntimeError):
    pass


def database_url(data_dir: Path | None, url: str | None) -> str:
    if url:
        return url
    if data_dir is None:
        raise StoreError("recording: neither a data directory nor a database URL")
    data_dir.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{data_dir / DB_FILE}"


def open_store(url: str) -> SqlEngine:
    """The database at `url`, created or upgraded to SCHEMA_VERSION."""
    eng = create_engine(url, pool_pre_ping=True)
    if eng.dialect.name == "sqlite":
        @event.listens_for(eng, "connect")
        def _pragmas(dbapi_conn, _record):
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")       # readers never block the writer, nor it them
            cur.execute("PRAGMA synchronous=FULL")       # a commit is on disk (fsync) when it returns
            cur.execute("PRAGMA busy_timeout=10000")
            cur.close()
    with eng.begin() as conn:
        names = set(inspect(conn).get_table_names())
        if "meta" not in names:
            md.create_all(conn)
            conn.execute(meta.insert().values(key="schema_version", value=str(SCHEMA_VERSION)))
            return eng
        version = int(conn.execute(select(meta.c.value).where(meta.c.key == "schema_version")).scalar() or 0)
        if version > SCHEMA_VERSION:
            raise StoreError(f"recording: the database {eng.url.render_as_string(hide_password=True)} is of schema "
                             f"version {version}, newer than this server's {SCHEMA_VERSION}")
        while version < SCHEMA_VERSION:
            if version not in UPGRADES:
                raise StoreError(f"recording: no upgrade from schema version {version}")
            UPGRADES[version](conn)
            version += 1
            conn.execute(meta.update().where(meta.c.key == "schema_version").values(value=str(version)))
            log.info("recording database upgraded to schema version %d", version)
    return eng


def schema_version(eng: SqlEngine) -> int:
    with eng.connect() as conn:
        return int(conn.execute(select(meta.c.value).where(meta.c.key == "schema_version")).scalar())


class Recorder:
    """The web process's writer: `put` queues a write (any thread), the writer thread commits batches,
    `durable` holds a future back until everything queued before it completed is committed."""

    def __init__(self, url: str):
        self.url = url
        self.db = open_store(url)
        self.kind = self.db.dialect.name
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._seq = 0                     # writes queued
        self._done = 0                    # writes committed (or failed)
        self._waiters: list[tuple[int, Any, Any]] = []    # (seq, loop, callback)
        self.errors = 0
        self.commits = 0
        self.rows = 0
        self.last_error: str | None = None
        self.last_error_at = 0.0
        self._seen: dict[str, float] = {}
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ queueing
    def put(self, op: str, *args) -> int:
        with self._lock:
            self._seq += 1
            seq = self._seq
        self._q.put((seq, op, args))
        return seq

    def session(self, row: dict) -> None:
        self.put("session", row)

    def event(self, sid: str, idx: int, entry_json: bytes, entry: dict) -> None:
        cmd = entry["command"]
        self.put("event", {"session_id": sid, "idx": idx, "step": int(entry["step"]), "t": float(entry["t"]),
                           "type": str(cmd.get("type"))[:32], "ok": bool(entry["result"].get("ok", True)),
                           "entry": entry_json.decode()})

    def checkpoint(self, sid: str, step: int, n_events: int, blob: bytes, source: str = "worker") -> None:
        self.put("checkpoint", {"session_id": sid, "step": int(step), "events": int(n_events), "blob": blob,
                                "source": source})

    def seen(self, sid: str, step: int, force: bool = False) -> None:
        """A live session's progress, at most every SEEN_PERIOD_S (where it ended if the server dies)."""
        now = time.time()
        if force or now - self._seen.get(sid, 0.0) >= SEEN_PERIOD_S:
            self._seen[sid] = now
            self.put("seen", sid, int(step), now)

    def end(self, sid: str, step: int, reason: str) -> None:
        self._seen.pop(sid, None)
        self.put("end", sid, int(step), time.time(), reason)

    def sync_seq(self) -> int:
        return self._seq

    def when_done(self, seq: int, callback, loop) -> None:
        """callback() on `loop` once write `seq` is committed (at once if it is)."""
        with self._lock:
            if self._done >= seq:
                ready = True
            else:
                ready = False
                self._waiters.append((seq, loop, callback))
        if ready:
            callback()

    async def flush(self) -> None:
        """Wait until everything queued so far is committed."""
        loop = asyncio.get_running_loop()
        fut = loop.create_future()
        def done() -> None:
            if not fut.done():
                fut.set_result(None)
        # Called from the writer thread: hand it to the loop.
        self.when_done(self._seq, lambda: loop.is_closed() or loop.call_soon_threadsafe(done), loop)
        await fut

    def durable(self, fut: asyncio.Future) -> asyncio.Future:
        """A future with `fut`'s outcome, completed only once every write queued by the time `fut`
        completed is committed (a command's log entries reach here before its answer: server/host.py)."""
        loop = fut.get_loop()
        out = loop.create_future()

        def relay(_f=None):
            if out.done():
                return
            if fut.cancelled():
                out.cancel()
            elif fut.exception() is not None:
                out.set_exception(fut.exception())
            else:
                out.set_result(fut.result())

        def done(f: asyncio.Future) -> None:
            if f.cancelled():
                out.cancel()
                return
            self.when_done(self._seq, lambda: loop.call_soon_threadsafe(relay) if not loop.is_closed() else None,
                           loop)

        fut.add_done_callback(done)
        return out

    # ------------------------------------------------------------------ the writer thread
    def _run(self) -> None:
        while True:
            first = self._q.get()
            if first is None:
                return
            batch = [first]
            stop = False
            while len(batch) < BATCH_MAX:
                try:
                    item = self._q.get_nowait()
                except queue.Empty:
                    break
                if item is None:
                    stop = True
                    break
                batch.append(item)
            try:
                self._write(batch)
            except Exception as err:       # one by one, so one bad row costs only itself
                for item in batch:
                    try:
                        self._write([item])
                    except Exception as err1:
                        self._failed(item, err1)
                log.debug("batch write failed (%s); written one by one", err)
            self._finish(batch[-1][0])
            if stop:
                return

    def _failed(self, item, err: Exception) -> None:
        self.errors += 1
        self.last_error = f"{item[1]}: {type(err).__name__}: {err}"[:500]
        self.last_error_at = time.time()
        if self.errors <= 10 or self.errors % 1000 == 0:
            log.error("recording: a %s write failed (%d so far): %s", item[1], self.errors, self.last_error)

    def _finish(self, seq: int) -> None:
        with self._lock:
            self._done = max(self._done, seq)
            ready = [w for w in self._waiters if w[0] <= self._done]
            self._waiters = [w for w in self._waiters if w[0] > self._done]
        for _, _loop, cb in ready:
            try:
                cb()
            except RuntimeError:           # its loop is closed
                pass

    def _write(self, batch: list) -> None:
        ev = [a[0] for _, op, a in batch if op == "event"]
        with self.db.begin() as conn:
            for _, op, a in batch:
                if op == "session":
                    conn.execute(sessions.delete().where(sessions.c.id == a[0]["id"]))
                    conn.execute(sessions.insert().values(**a[0]))
            if ev:
                conn.execute(events.insert(), ev)
            for _, op, a in batch:
                if op == "checkpoint":
                    conn.execute(checkpoints.delete().where(checkpoints.c.session_id == a[0]["session_id"],
                                                            checkpoints.c.step == a[0]["step"]))
                    conn.execute(checkpoints.insert().values(**a[0]))
                elif op == "seen":
                    sid, step, now = a
                    conn.execute(sessions.update().where(sessions.c.id == sid, sessions.c.last_step < step)
                                 .values(last_step=step, seen_at=now))
                elif op == "end":
                    sid, step, now, reason = a
                    conn.execute(sessions.update().where(sessions.c.id == sid, sessions.c.ended_at.is_(None))
                                 .values(ended_at=now, end_reason=reason, seen_at=now))
                    conn.execute(sessions.update().where(sessions.c.id == sid, sessions.c.last_step < step)
                                 .values(last_step=step))
                elif op == "call":
                    a[0](conn)
        self.commits += 1
        self.rows += len(batch)

    def call(self, fn) -> None:
        """fn(conn) in the writer's next transaction (imports, results: writes in the one writer's order)."""
        self.put("call", fn)

    def close(self, timeout: float = 5.0) -> None:
        self._q.put(None)
        self._thread.join(timeout)
        self.db.dispose()

    @property
    def health(self) -> str | None:
        """Why recording is degraded (a write failed within the last minute), or None."""
        if self.last_error and time.time() - self.last_error_at < 60.0:
            return f"recording: database write failed ({self.errors} so far): {self.last_error}"
        return None

    # ------------------------------------------------------------------ start-up
    def close_interrupted(self) -> int:
        """Sessions a previous run left open (it died): ended where they were last seen."""
        with self.db.begin() as conn:
            rows = conn.execute(select(sessions.c.id, sessions.c.seen_at, sessions.c.started_at)
                                .where(sessions.c.ended_at.is_(None))).all()
            for sid, seen, started in rows:
                last = conn.execute(select(func.max(events.c.step)).where(events.c.session_id == sid)).scalar() or 0
                for (entry,) in conn.execute(select(events.c.entry).where(events.c.session_id == sid,
                                                                         events.c.type == "step")):
                    last = max(last, entry_end(orjson.loads(entry)))
                ck = conn.execute(select(func.max(checkpoints.c.step))
                                  .where(checkpoints.c.session_id == sid)).scalar() or 0
                conn.execute(sessions.update().where(sessions.c.id == sid)
                             .values(ended_at=seen or started, end_reason="the server stopped without ending it"))
                conn.execute(sessions.update().where(sessions.c.id == sid, sessions.c.last_step < max(last, ck))
                             .values(last_step=max(last, ck)))
        return len(rows)
