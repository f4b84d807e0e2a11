"""The FastAPI app: REST + websocket API of docs/architecture.md ("Server API"), static web/, /metrics.

Errors are 4xx/5xx with {"detail": "<field>: <message> (allowed range [lo, hi] unit)"}.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

from fastapi import FastAPI, Header, Request, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError
from starlette.websockets import WebSocketDisconnect, WebSocketState

from server.commands import (COMMANDS, MAX_RATE, CommandError, CreateSession, SubscribeMsg, parse_command,
                             validation_message)
from server.engine import Engine
from server.metrics import render
from server.presets import PresetStore
from server.streaming import ClientStream
from server.twin import router as twin_router
from sim.config import load_scenario, scenario_names

log = logging.getLogger("server")
ROOT = Path(__file__).resolve().parent.parent
TOKEN_HEADER = "X-Control-Token"


@dataclass
class Settings:
    host: str = "127.0.0.1"
    port: int = 8000
    scenario: str = "training"          # default scenario of POST /api/sessions without one
    max_sessions: int = 100
    workers: int = field(default_factory=lambda: min(2, os.cpu_count() or 1))
    worker_mode: str = "process"        # "process" (uses the cores) or "thread" (debugging)
    viser: bool = True
    viser_port: int = 8080
    viser_hdri: str | None = None       # None: no environment map (it stalls software WebGL)
    allowed_origins: tuple[str, ...] = ()
    idle_timeout: float = 1800.0        # s without clients or commands before a session is removed; 0 = never
    web_dir: Path = ROOT / "web"
    presets_file: Path | None = None
    use_dp: bool = True
    log_level: str = "INFO"


def origin_allowed(origin: str | None, host: str | None, allowed: tuple[str, ...]) -> bool:
    """Same-host only: the Origin's host:port must be the Host the client connected to (or listed)."""
    if origin is None:
        return True                       # not a browser (browsers always send Origin on websockets)
    if origin in allowed or "*" in allowed:
        return True
    return host is not None and urlsplit(origin).netloc.lower() == host.lower()


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    if settings.scenario not in scenario_names():
        raise ValueError(f"scenario: unknown scenario {settings.scenario!r} (allowed: {', '.join(scenario_names())})")
    engine = Engine(workers=settings.workers, max_sessions=settings.max_sessions, mode=settings.worker_mode,
                    use_dp=settings.use_dp, log_level=settings.log_level)
    presets = PresetStore(settings.presets_file)
    scenarios = [{"name": n, "description": load_scenario(n).description, "default": n == settings.scenario}
                 for n in scenario_names()]
    state: dict = {"viewer": None, "gain_schema": None}

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        await engine.start()
        if settings.viser:
            from server.viewer import HullView
            state["viewer"] = await asyncio.to_thread(
                HullView, engine, settings.host, settings.viser_port, settings.viser_hdri)
        reaper = asyncio.create_task(_reap_idle())
        try:
            yield
        finally:
            reaper.cancel()
            if state["viewer"] is not None:
                state["viewer"].stop()
            twin_helper.stop()
            await engine.stop()

    async def _reap_idle() -> None:
        while True:
            await asyncio.sleep(min(30.0, settings.idle_timeout or 30.0))
            if settings.idle_timeout <= 0:
                continue
            now = time.monotonic()
            for sid, rec in list(engine.sessions.items()):
                if not rec.clients and now - rec.last_active > settings.idle_timeout:
                    log.info("session %s idle for %.0f s: removed", sid, now - rec.last_active)
                    await engine.delete(sid)

    app = FastAPI(title="Cybership II DP console", version="0.1.0", lifespan=lifespan,
                  description="Sessions of the DP simulator, streamed over websockets; see docs/architecture.md.")
    app.state.engine = engine
    app.state.settings = settings
    app.state.ui = state

    @app.exception_handler(CommandError)
    async def _command_error(request: Request, err: CommandError):
        return JSONResponse({"detail": err.message}, status_code=err.status)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(request: Request, err: RequestValidationError):
        msgs = []
        for e in err.errors():
            loc = ".".join(str(p) for p in e["loc"] if p not in ("body", "query", "path", "header"))
            msgs.append(f"{loc or '(request)'}: {e['msg']}")
        return JSONResponse({"detail": "; ".join(msgs)}, status_code=422)

    # ------------------------------------------------------------------ helpers
    async def body_json(request: Request) -> object:
        raw = await request.body()
        if not raw.strip():
            return {}
        try:
            return json.loads(raw)
        except (ValueError, UnicodeDecodeError) as err:
            raise CommandError(400, f"body: malformed JSON ({err})") from None

    def need_token(rec, token: str | None) -> None:
        if token is None:
            raise CommandError(401, f"{TOKEN_HEADER}: missing: commands need the session's control token "
                                    "(returned by POST /api/sessions); without it a client can watch but not steer")
        if not rec.token_ok(token):
            raise CommandError(403, f"{TOKEN_HEADER}: does not match the control token of session {rec.id}")

    async def gain_schema() -> dict | None:
        """The DP system's gain schema (for checking presets), from any running session."""
        if state["gain_schema"] is None:
            for rec in engine.sessions.values():
                try:
                    state["gain_schema"] = (await engine.request(rec.worker, "gains", sid=rec.id))["schema"]
                    break
                except CommandError:
                    continue
        return state["gain_schema"]

    async def resolve(cmd: dict) -> dict:
        # A server-side preset goes into the log with its values, so the log alone replays the run.
        if cmd["type"] == "preset":
            gains = presets.get(cmd["name"])
            if gains is not None:
                cmd = {**cmd, "gains": gains}
        return cmd

    # ------------------------------------------------------------------ REST
    @app.get("/api/health", tags=["server"])
    async def health():
        alive = sum(1 for w in engine.workers if w.alive)
        body = {"ok": alive == len(engine.workers) and alive > 0, "workers": alive, "sessions": len(engine.sessions),
                "dp": engine.dp_available}
        return JSONResponse(body, status_code=200 if body["ok"] else 503)

    @app.get("/api/scenarios", tags=["sessions"])
    async def list_scenarios():
        return scenarios

    @app.post("/api/sessions", tags=["sessions"], status_code=201,
              openapi_extra={"requestBody": {"content": {"application/json": {
                  "schema": CreateSession.model_json_schema()}}}})
    async def create_session(request: Request):
        data = await body_json(request)
        try:
            req = CreateSession.model_validate(data)
        except ValidationError as err:
            raise CommandError(422, validation_message(err, CreateSession)) from None
        name = req.scenario or settings.scenario
        if name not in scenario_names():
            raise CommandError(422, f"scenario: unknown scenario {name!r} (allowed: {', '.join(scenario_names())})")
        twin = req.twin.model_dump() if req.twin is not None else None
        rec = await engine.create(name, req.seed, twin)
        return JSONResponse({"id": rec.id, "control_token": rec.token, "scenario": name, "seed": req.seed,
                             "ws": f"/ws/sessions/{rec.id}", **({"twin": twin} if twin else {})},
                            status_code=201)

    @app.get("/api/sessions", tags=["sessions"])
    async def list_sessions():
        infos = await engine.summaries()
        return [engine.summary(rec, infos.get(sid)) for sid, rec in engine.sessions.items()]

    @app.get("/api/sessions/{sid}", tags=["sessions"])
    async def get_session(sid: str):
        rec = engine.get(sid)
        info = await engine.request(rec.worker, "summary")
        return engine.summary(rec, info.get(sid))

    @app.get("/api/sessions/{sid}/state", tags=["sessions"])
    async def get_state(sid: str):
        rec = engine.get(sid)
        return Response(await engine.request(rec.worker, "state", sid=sid), media_type="application/json")

    @app.delete("/api/sessions/{sid}", tags=["sessions"])
    async def delete_session(sid: str, x_control_token: str | None = Header(None)):
        rec = engine.get(sid)
        need_token(rec, x_control_token)
        await engine.delete(sid)
        return {"ok": True, "deleted": sid}

    @app.get("/api/sessions/{sid}/events", tags=["sessions"])
    async def get_events(sid: str, since: int = 0):
        rec = engine.get(sid)
        return await engine.request(rec.worker, "events", sid=sid, since=max(0, since))

    @app.get("/api/sessions/{sid}/gains", tags=["gains"])
    async def get_gains(sid: str):
        rec = engine.get(sid)
        out = await engine.request(rec.worker, "gains", sid=sid)
        state["gain_schema"] = out["schema"]
        out["presets"] = list(dict.fromkeys(list(out["presets"]) + [p["name"] for p in presets.list()]))
        return out

    @app.get("/api/presets", tags=["gains"])
    async def list_presets():
        return presets.list()

    @app.post("/api/presets", tags=["gains"], status_code=201)
    async def save_preset(request: Request):
        data = await body_json(request)
        if not isinstance(data, dict):
            raise CommandError(422, "body: must be an object {name, gains}")
        extra = set(data) - {"name", "gains"}
        if extra:
            raise CommandError(422, f"{sorted(extra)[0]}: unknown field (allowed: name, gains)")
        saved = presets.save(data.get("name"), data.get("gains"), await gain_schema())
        return JSONResponse(saved, status_code=201)

    def add_command_route(kind: str) -> None:
        model = COMMANDS[kind]

        async def command(sid: str, request: Request, x_control_token: str | None = Header(None)):
            rec = engine.get(sid)
            need_token(rec, x_control_token)
            cmd = await resolve(parse_command(kind, await body_json(request)))
            out = await engine.command(rec, cmd)
            return {"ok": True, **out}

        command.__name__ = f"command_{kind}"
        app.add_api_route(f"/api/sessions/{{sid}}/commands/{kind}", command, methods=["POST"], tags=["commands"],
                          summary=f"{kind} command", description=(model.__doc__ or "") +
                          f"\n\nNeeds the `{TOKEN_HEADER}` header. The same body, plus `\"type\": \"{kind}\"`, "
                          "works as a websocket message.",
                          openapi_extra={"requestBody": {"required": False, "content": {
                              "application/json": {"schema": model.model_json_schema()}}}})

    for kind in COMMANDS:
        add_command_route(kind)

    @app.post("/api/sessions/{sid}/commands/{kind}", tags=["commands"], include_in_schema=False)
    async def unknown_command(sid: str, kind: str):
        engine.get(sid)
        raise CommandError(404, f"type: unknown command type {kind!r} (allowed: {', '.join(COMMANDS)})")

    twin_api, twin_helper = twin_router(engine)     # A/B twin exports and the thesis run (issue 7)
    app.include_router(twin_api)

    @app.get("/api/viser", tags=["server"])
    async def viser_info(request: Request):
        v = state["viewer"]
        if v is None:
            raise CommandError(503, "3D view: not running (the server was started with --no-viser)")
        host = request.url.hostname or settings.host
        return {"port": v.port, "url": f"http://{host}:{v.port}/", "session": engine.viewer_session,
                "clients": v.client_count()}

    @app.get("/metrics", tags=["server"], response_class=PlainTextResponse)
    async def metrics():
        return PlainTextResponse(render(engine, state["viewer"]), media_type="text/plain; version=0.0.4")

    # ------------------------------------------------------------------ websocket
    @app.websocket("/ws/sessions/{sid}")
    async def ws_session(websocket: WebSocket, sid: str, rate: float = 20.0, token: str | None = None):
        if not origin_allowed(websocket.headers.get("origin"), websocket.headers.get("host"),
                              settings.allowed_origins):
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
            notes.append(f"rate: {rate:g} Hz is outside the allowed range [0.5, {MAX_RATE:g}] Hz; "
                         f"using {min(max(rate, 0.5), MAX_RATE) if rate == rate else 20:g} Hz")
            rate = min(max(rate, 0.5), MAX_RATE) if rate == rate else 20.0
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
        sender = asyncio.create_task(client.run_sender())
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
                await handle_message(rec, client, text or "")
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

    async def handle_message(rec, client: ClientStream, text: str) -> None:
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
                client.send_message({"type": "error", "command": kind,
                                     "message": validation_message(err, SubscribeMsg)})
                return
            client.set_rate(sub.rate)
            engine._update_rate(rec)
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
            cmd = await resolve(parse_command(kind, data))
            fut = engine.submit_command(rec, cmd)
        except CommandError as err:
            client.send_message({"type": "error", "command": kind, "message": err.message})
            return
        # Commands go to the worker in order; the ack follows when it answers, without holding up reading.
        asyncio.create_task(_ack(client, kind, fut))

    async def _ack(client: ClientStream, kind: str, fut: asyncio.Future) -> None:
        try:
            out = await asyncio.wait_for(fut, 15.0)
        except CommandError as err:
            client.send_message({"type": "error", "command": kind, "message": err.message})
        except asyncio.TimeoutError:
            client.send_message({"type": "error", "command": kind, "message": f"{kind}: no answer in time"})
        else:
            client.send_message({"type": "ack", "command": kind, **out})

    # ------------------------------------------------------------------ static web/
    @app.get("/", include_in_schema=False)
    async def index():
        page = settings.web_dir / "index.html"
        if page.is_file():
            return HTMLResponse(page.read_text(encoding="utf-8"))
        return HTMLResponse("<!doctype html><title>DP console</title><p>The web console (web/index.html) is not "
                            "there yet. The API is up: <a href='/docs'>/docs</a>.</p>")

    if settings.web_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.web_dir, html=True), name="web")
    return app
