"""The server's limits on what a client may send: JSON nesting depth and message rates.

Nothing here imports the web framework (the session workers import server.errors, not this, but the
depth check is plain Python either way).
"""
from __future__ import annotations

import re
import time

# Deepest JSON nesting accepted in a body or a websocket message. The deepest real body is a preset,
# {gains: {group: {name: [values]}}}, 4 levels; json.loads itself overflows the stack near 1000.
MAX_JSON_DEPTH = 16
MAX_WS_MESSAGE = 64 * 1024          # bytes of one websocket message (the protocol cap is larger, see __main__)

_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)
_BRACKETS = re.compile(r"[\[\]{}]")


def json_too_deep(text: str | bytes, limit: int = MAX_JSON_DEPTH) -> bool:
    """True when the JSON text nests arrays/objects deeper than `limit` (checked before parsing, so a
    hostile '[[[[...' never reaches json.loads). Brackets inside strings do not count."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    if text.count("[") + text.count("{") <= limit:      # the usual case: too few brackets to nest that deep
        return False
    depth = 0
    for b in _BRACKETS.findall(_STRING.sub("", text)):
        if b in "[{":
            depth += 1
            if depth > limit:
                return True
        else:
            depth -= 1
    return False


class TokenBucket:
    """`rate` events per second sustained, `burst` at once: take() is False when the budget is spent."""

    def __init__(self, rate: float, burst: float, clock=time.monotonic):
        self.rate = float(rate)
        self.burst = float(burst)
        self.clock = clock
        self.tokens = float(burst)
        self.stamp = clock()

    def take(self) -> bool:
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.rate)
        self.stamp = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False
