"""One websocket client's outgoing stream: its own frame rate, and frame dropping when it is slow.

The client holds at most one pending frame (the latest). A frame that arrives while the previous one
is still waiting to be sent replaces it and counts as dropped, so a slow or stalled client never
queues up state, never slows the simulation, and never holds up the other clients: each client has
its own sender task.

The client's rate is a ceiling for every frame, those a command forces out early included: a frame
goes out no sooner than MIN_GAP periods after the previous one (a forced frame that comes too soon
waits for its turn, and a newer frame meanwhile takes its place, which is decimation, not a drop).

Acks and errors go through a queue ahead of the frames. It is bounded by backpressure: while
CONTROL_QUEUE replies wait, the receive loop stops reading this client (server/routes/stream.py
awaits room()), so every message still gets its reply and a flooding client only slows itself.
"""
from __future__ import annotations

import asyncio
import itertools
import json
import time
from collections import deque

_ids = itertools.count(1)
CONTROL_QUEUE = 256   # replies waiting to be sent before reading this client pauses
MIN_GAP = 0.95        # of the client's frame period: the least time between two frames (jitter allowance)


class ClientStream:
    def __init__(self, ws, session_id: str, rate: float, can_control: bool, clock=time.monotonic):
        self.id = next(_ids)
        self.ws = ws
        self.session_id = session_id
        self.rate = rate
        self.can_control = can_control
        self.instructor = False         # connected with the instructor's token
        self.clock = clock
        self.next_due = 0.0
        self.frame: str | None = None
        self.held = False               # the pending frame waits for the client's rate, not for the socket
        self.last_frame_at = -1e9
        self.control: deque[str] = deque()
        self.wake = asyncio.Event()
        self.drained = asyncio.Event()
        self.drained.set()
        self.sent = 0
        self.dropped = 0
        self.rate_limited = 0
        self.closed = False
        self.session_gone = False
        self.ending = False
        self._timer: asyncio.TimerHandle | None = None

    def set_rate(self, rate: float) -> None:
        self.rate = rate
        self.next_due = 0.0

    def offer(self, text: str, wall: float, pub_rate: float, force: bool = False) -> None:
        """A new frame of the session (published at pub_rate). Decimated to this client's rate."""
        if not force:
            tolerance = 0.5 / max(pub_rate, self.rate)
            if wall < self.next_due - tolerance:
                return                              # not this client's turn: decimation, not a drop
            period = 1.0 / self.rate
            self.next_due = self.next_due + period if wall - self.next_due < period else wall + period
        if self.frame is not None and not self.held:
            self.dropped += 1                       # the previous frame was never sent: the client is slow
        self.frame = text
        self.held = False
        self.wake.set()

    def send_message(self, msg: dict) -> None:
        self.control.append(json.dumps(msg, separators=(",", ":")))
        if len(self.control) >= CONTROL_QUEUE:
            self.drained.clear()
        self.wake.set()

    async def room(self) -> None:
        """Return once fewer than CONTROL_QUEUE replies wait to be sent."""
        await self.drained.wait()

    def close_session(self, why: str = "it was deleted") -> None:
        """The session is gone: tell the client and end the stream."""
        self.session_gone = True
        self.send_message({"type": "error", "message": f"session: session {self.session_id} ended: {why}"})

    def end(self) -> None:
        """End the stream after the messages queued (the server is shutting down)."""
        self.ending = True
        self.wake.set()

    async def run_sender(self) -> None:
        try:
            while not self.closed:
                await self.wake.wait()
                self.wake.clear()
                while self.control:
                    await self.ws.send_text(self.control.popleft())
                    if len(self.control) < CONTROL_QUEUE:
                        self.drained.set()
                if self.session_gone:
                    await self.ws.close(code=4404, reason="session deleted")
                    return
                if self.ending:
                    await self.ws.close(code=1001, reason="server shutting down")
                    return
                if self.frame is None:
                    continue
                wait = self.last_frame_at + MIN_GAP / self.rate - self.clock()
                if wait > 0:                        # too soon for this client's rate: hold it
                    self.held = True
                    if self._timer is None:
                        self._timer = asyncio.get_running_loop().call_later(wait, self._due)
                    continue
                frame, self.frame, self.held = self.frame, None, False
                self.last_frame_at = self.clock()
                await self.ws.send_text(frame)
                self.sent += 1
        except Exception:
            # The peer went away mid-send; the receive side notices and detaches us.
            self.closed = True
        finally:
            self.drained.set()

    def _due(self) -> None:
        self._timer = None
        self.wake.set()
