"""One websocket client's outgoing stream: its own frame rate, and frame dropping when it is slow.

The client holds at most one pending frame (the latest). A frame that arrives while the previous one
is still waiting to be sent replaces it and counts as dropped, so a slow or stalled client never
queues up state, never slows the simulation, and never holds up the other clients: each client has
its own sender task. Acks and errors go through a small bounded queue ahead of the frames.
"""
from __future__ import annotations

import asyncio
import itertools
import json
from collections import deque

_ids = itertools.count(1)
CONTROL_QUEUE = 256   # acks/errors waiting to be sent; beyond this the oldest are dropped


class ClientStream:
    def __init__(self, ws, session_id: str, rate: float, can_control: bool):
        self.id = next(_ids)
        self.ws = ws
        self.session_id = session_id
        self.rate = rate
        self.can_control = can_control
        self.next_due = 0.0
        self.frame: str | None = None
        self.control: deque[str] = deque(maxlen=CONTROL_QUEUE)
        self.wake = asyncio.Event()
        self.sent = 0
        self.dropped = 0
        self.control_dropped = 0
        self.closed = False
        self.session_gone = False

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
        if self.frame is not None:
            self.dropped += 1                       # the previous frame was never sent: the client is slow
        self.frame = text
        self.wake.set()

    def send_message(self, msg: dict) -> None:
        if len(self.control) == self.control.maxlen:
            self.control_dropped += 1
        self.control.append(json.dumps(msg, separators=(",", ":")))
        self.wake.set()

    def close_session(self, why: str = "it was deleted") -> None:
        """The session is gone: tell the client and end the stream."""
        self.session_gone = True
        self.send_message({"type": "error", "message": f"session: session {self.session_id} ended: {why}"})

    async def run_sender(self) -> None:
        try:
            while not self.closed:
                await self.wake.wait()
                self.wake.clear()
                while self.control:
                    await self.ws.send_text(self.control.popleft())
                if self.session_gone:
                    await self.ws.close(code=4404, reason="session deleted")
                    return
                frame, self.frame = self.frame, None
                if frame is not None:
                    await self.ws.send_text(frame)
                    self.sent += 1
        except Exception:
            # The peer went away mid-send; the receive side notices and detaches us.
            self.closed = True
