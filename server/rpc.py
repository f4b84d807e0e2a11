"""Requests over one multiprocessing Pipe between the web process and a child (a session worker,
server/host.py, or the job helper, server/twin_jobs.py).

    parent → child   (op, id, args)              id = None: a notification, no answer
    child → parent   ("ok", id, payload) · ("error", id, {"status", "detail"}) · ("progress", id, x)
                     (event, None, payload)      anything else: handed to on_event (frames, stats, ready)

`Channel` is the parent's end. Every request has an id, `call` a timeout, and when the child exits
(or the channel is closed because it is replaced) every request still waiting fails at once with a
503, so no caller ever waits for an answer that cannot come. A reader thread per channel hands the
child's messages to the event loop in the order they were sent; a writer thread sends the requests in
the order they were made, so the event loop never blocks on a full pipe (a busy child, a large payload).
"""
from __future__ import annotations

import asyncio
import itertools
import logging
import queue
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from server.errors import CommandError

log = logging.getLogger("server.rpc")


class Channel:
    def __init__(self, conn, name: str, loop: asyncio.AbstractEventLoop,
                 on_event: Callable[[str, Any], None] | None = None, on_exit: Callable[[], None] | None = None):
        self.conn = conn
        self.name = name                  # for messages: "session worker 0", "the job helper"
        self.loop = loop
        self.on_event = on_event
        self.on_exit = on_exit
        self.alive = True
        self.last_heard = time.monotonic()   # set by the reader thread: the worker heartbeat's clock
        self._ids = itertools.count(1)
        self._pending: dict[int, tuple[asyncio.Future, Callable[[Any], None] | None]] = {}
        self._outbox: queue.SimpleQueue = queue.SimpleQueue()
        self._reader = threading.Thread(target=self._read, name=f"rpc-{name}", daemon=True)
        self._reader.start()
        self._writer = threading.Thread(target=self._write, name=f"rpc-out-{name}", daemon=True)
        self._writer.start()

    # ------------------------------------------------------------------ requests
    def submit(self, op: str, args: dict | None = None, progress: Callable[[Any], None] | None = None,
               send: bool = True) -> tuple[int, asyncio.Future]:
        """Register a request and (unless send=False) queue it now, so requests keep their order."""
        if not self.alive:
            raise CommandError(503, f"{self.name} is not running")
        req_id = next(self._ids)
        fut = self.loop.create_future()
        self._pending[req_id] = (fut, progress)
        fut.add_done_callback(lambda _f, i=req_id: self._pending.pop(i, None))
        if send:
            try:
                self.send((op, req_id, args or {}))
            except BaseException:
                fut.cancel()
                raise
        return req_id, fut

    async def call(self, op: str, args: dict | None = None, timeout: float = 15.0,
                   progress: Callable[[Any], None] | None = None) -> Any:
        """Send a request and wait for its answer: CommandError 504 after `timeout` s, 503 if the child exits."""
        req_id, fut = self.submit(op, args, progress)
        return await self.wait(op, fut, timeout)

    async def wait(self, op: str, fut: asyncio.Future, timeout: float) -> Any:
        try:
            return await asyncio.wait_for(fut, timeout)
        except TimeoutError:
            raise CommandError(504, f"{op}: {self.name} did not answer within {timeout:g} s") from None

    def notify(self, op: str, args: dict | None = None) -> None:
        """A message that expects no answer (e.g. a publish rate, or the delete of an orphan session)."""
        self.send((op, None, args or {}))

    def send(self, msg: tuple) -> None:
        """Queue a message for the writer thread (never blocks)."""
        if not self.alive:
            raise CommandError(503, f"{self.name} is not running")
        self._outbox.put(msg)

    def _write(self) -> None:
        while True:
            msg = self._outbox.get()
            if msg is None:
                return
            try:
                self.conn.send(msg)
            except (OSError, ValueError):  # the pipe broke: the child is gone; the reader closes the channel
                return

    # ------------------------------------------------------------------ answers
    def _read(self) -> None:
        while True:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError, TypeError):
                break
            self.last_heard = time.monotonic()
            try:
                self.loop.call_soon_threadsafe(self._on_message, msg)
            except RuntimeError:      # the loop is closed (shutdown)
                return
        try:
            self.conn.close()         # here, in the only thread that reads it (no fd reuse under a reader)
        except OSError:
            pass
        try:
            self.loop.call_soon_threadsafe(self.close, "exited")
        except RuntimeError:
            pass

    def _on_message(self, msg: tuple) -> None:
        kind, req_id, payload = msg
        if req_id is None:
            if self.on_event is not None:
                self.on_event(kind, payload)
            return
        fut, progress = self._pending.get(req_id, (None, None))
        if fut is None or fut.done():
            return                    # timed out or cancelled meanwhile: the late answer is dropped
        if kind == "progress":
            if progress is not None:
                progress(payload)
        elif kind == "ok":
            fut.set_result(payload)
        else:
            fut.set_exception(CommandError(payload["status"], payload["detail"]))

    def close(self, why: str = "was stopped") -> None:
        """No more answers will come: fail every waiting request (503) and tell the owner once."""
        if not self.alive:
            return
        self.alive = False
        self._outbox.put(None)
        for fut, _ in list(self._pending.values()):
            if not fut.done():
                fut.set_exception(CommandError(503, f"{self.name} {why} before it answered"))
        self._pending.clear()
        if self.on_exit is not None:
            self.on_exit()

    @property
    def pending(self) -> int:
        return len(self._pending)


# ---------------------------------------------------------------------- the child's side
def answer(conn, req_id: int | None, what: str, run: Callable[..., Any], *args: Any) -> None:
    """Run one request, run(*args), and send its answer: ok, or error with the CommandError's status
    (500 for a bug). `what` names the request in the log and the message."""
    try:
        payload = run(*args)
    except CommandError as err:
        reply: tuple = ("error", req_id, {"status": err.status, "detail": err.message})
    except Exception as err:          # a bug: reported to the caller, the child goes on
        log.error("%s failed:\n%s", what, traceback.format_exc())
        reply = ("error", req_id, {"status": 500, "detail": f"{what}: internal error: {type(err).__name__}: {err}"})
    else:
        reply = ("ok", req_id, payload)
    if req_id is not None:
        conn.send(reply)


def event(conn, kind: str, payload: Any) -> None:
    """An unsolicited message to the parent (frames, stats, ready)."""
    conn.send((kind, None, payload))


def progress(conn, req_id: int, value: Any) -> None:
    conn.send(("progress", req_id, value))
