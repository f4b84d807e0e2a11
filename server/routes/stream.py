"""WS /ws/sessions/{sid}?rate=20&token=...: state frames out, commands in (docs/architecture.md
"Server API"). Without the token a connection watches only. The Origin must be this host."""
from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from urllib.parse import urlsplit

from fastapi import APIRouter, WebSocket
from pydantic import ValidationError
from starlette.websockets import WebSocketDisconnect, WebSocketState

from server.commands import COMMANDS, MAX_RATE, SubscribeMsg, parse_command
from server.deps import Services, ServicesDep
from server.engine import SessionRecord
from server.errors import CommandError, validation_detail
from server.streaming import ClientStream
from server.tasks import spawn

log = logging.getLogger("server.stream")
router = APIRouter()
ACK_TIMEOUT_S = 15.0


def origin_allowed(origin: str | None, host: str | None, allowed: list[str] | tuple[str, ...]) -> bool:
    """Same-host only: the Origin's host:port must be the Host the client connected to (or listed)."""
    if origin is None:
        return True                       # not a browser (browsers always send Origin on websockets)
    if origin in allowed or "*" in allowed:
        return True
    return host is not None and urlsplit(origin).netloc.lower() == host.lower()


@router.websocket("/ws/sessions/{sid}")
async def ws_session(websocket: WebSocket, sid: str, svc: ServicesDep, rate: float = 20.0, token: str | None = None):
    engine = svc.engine
    if not origin_allowed(websocket.headers.get("origin"), websocket.headers.get("host"),
                          svc.settings.allow_origin):
        log.warning("websocket refused: origin %s is not this host", websocket.headers.get("origin"))
        await websocket.close(code=1008, reason="origin not allowed")
        return
    await websocket.accept()
    rec = engine.sessions.get(sid)
    if rec is None:
        await websocket.send_text(json.dumps({"type": "error", "message": f"session: no session {sid!r}"}))
        await websocket.close(code=4404, reason="no such session")
        return
    notes = []
    if not (rate == rate and 0.5 <= rate <= MAX_RATE):
        used = min(max(rate, 0.5), MAX_RATE) if rate == rate else 20.0
        notes.append(f"rate: {rate:g} Hz is outside the allowed range [0.5, {MAX_RATE:g}] Hz; using {used:g} Hz")
        rate = used
    can_control = rec.token_ok(token)
    if token is not None and not can_control:
        notes.append(f"token: does not match the control token of session {sid}; this connection can watch "
                     "but not steer")
    client = ClientStream(websocket, sid, rate, can_control)
    try:
        engine.attach(rec, client)
    except CommandError as err:
        await websocket.send_text(json.dumps({"type": "error", "message": err.message}))
        await websocket.close(code=1013, reason="too many clients")
        return
    for n in notes:
        client.send_message({"type": "error", "message": n})
    client.send_message({"type": "hello", "session": sid, "rate": rate, "control": can_control,
                         "dp": engine.dp_available})
    sender = spawn(client.run_sender(), name=f"ws-sender-{client.id}")
    try:
        while not client.closed and not client.session_gone:
            msg = await websocket.receive()
            if msg["type"] == "websocket.disconnect":
                break
            text = msg.get("text")
            if text is None and msg.get("bytes") is not None:
                try:
                    text = msg["bytes"].decode()
                except UnicodeDecodeError:
                    client.send_message({"type": "error", "message": "message: not UTF-8 text"})
                    continue
            await handle_message(svc, rec, client, text or "")
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        engine.detach(rec, client)
        client.closed = True
        client.wake.set()
        with contextlib.suppress(asyncio.TimeoutError, Exception):
            await asyncio.wait_for(sender, 1.0)
        sender.cancel()
        if websocket.application_state != WebSocketState.DISCONNECTED:
            with contextlib.suppress(Exception):
                await websocket.close()


async def handle_message(svc: Services, rec: SessionRecord, client: ClientStream, text: str) -> None:
    try:
        data = json.loads(text)
    except ValueError as err:
        client.send_message({"type": "error", "message": f"malformed JSON: {err}"})
        return
    if not isinstance(data, dict):
        client.send_message({"type": "error", "message": "message: must be a JSON object with a \"type\""})
        return
    kind = data.pop("type", None)
    if not isinstance(kind, str):
        client.send_message({"type": "error", "message": "type: missing (a string: subscribe or one of "
                                                        f"{', '.join(COMMANDS)})"})
        return
    if kind == "subscribe":
        try:
            sub = SubscribeMsg.model_validate(data)
        except ValidationError as err:
            client.send_message({"type": "error", "command": kind, "message": validation_detail(err, SubscribeMsg)})
            return
        client.set_rate(sub.rate)
        svc.engine.update_rate(rec)
        client.send_message({"type": "ack", "command": kind, "result": {"rate": sub.rate}})
        return
    if kind not in COMMANDS:
        client.send_message({"type": "error", "command": kind,
                             "message": f"type: unknown message type {kind!r} (allowed: subscribe, "
                                        f"{', '.join(COMMANDS)})"})
        return
    if not client.can_control:
        client.send_message({"type": "error", "command": kind,
                             "message": "token: this connection has no control token (connect with "
                                        "?token=<control_token>); it can watch but not steer"})
        return
    try:
        cmd = svc.presets.resolve(parse_command(kind, data))
        fut = svc.engine.submit_command(rec, cmd)
    except CommandError as err:
        client.send_message({"type": "error", "command": kind, "message": err.message})
        return
    # Commands go to the worker in order; the ack follows when it answers, without holding up reading.
    spawn(_ack(client, kind, fut), name=f"ws-ack-{client.id}")


async def _ack(client: ClientStream, kind: str, fut: asyncio.Future) -> None:
    try:
        out = await asyncio.wait_for(fut, ACK_TIMEOUT_S)
    except CommandError as err:
        client.send_message({"type": "error", "command": kind, "message": err.message})
    except TimeoutError:
        client.send_message({"type": "error", "command": kind, "message": f"{kind}: no answer in time"})
    else:
        client.send_message({"type": "ack", "command": kind, **out})
