"""Background tasks that cannot be garbage-collected half-way.

The event loop keeps only weak references to tasks: a task whose only strong references form a cycle
(task → its coroutine → a future → the task's wake-up callback) can be collected while it waits,
and its `finally`/`except` never run (e.g. a thesis job would stay "running" for ever). `spawn` keeps
each task in a set until it ends and logs an exception nobody awaited.
"""
from __future__ import annotations

import asyncio
import logging
from collections.abc import Coroutine
from typing import Any

log = logging.getLogger("server.tasks")
_running: set[asyncio.Task] = set()


def spawn(coro: Coroutine[Any, Any, Any], name: str | None = None) -> asyncio.Task:
    task = asyncio.get_running_loop().create_task(coro, name=name)
    _running.add(task)
    task.add_done_callback(_done)
    return task


def _done(task: asyncio.Task) -> None:
    _running.discard(task)
    if not task.cancelled() and task.exception() is not None:
        log.error("background task %s failed", task.get_name(), exc_info=task.exception())


def running() -> int:
    """Tasks alive now (a gauge for /metrics and tests)."""
    return len(_running)
