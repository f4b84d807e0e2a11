"""python -m server [--host 127.0.0.1] [--port 8000] [--scenario training] ... (--help for all)

The flags and their environment variables are server/settings.py's. Binds the socket itself (so a
busy port is one clear line and exit code 2, and --port 0 picks a free port), then runs uvicorn on
it. The log line "DP console: http://HOST:PORT/" names the real port.

Nothing here imports the web framework at module level: the session workers are spawned processes,
which import this module again (as __mp_main__) and must stay free of it.
"""
from __future__ import annotations

import asyncio
import errno
import logging
import re
import signal
import socket
import sys

from pydantic import ValidationError
from pydantic_settings import CliApp, SettingsError

from server.errors import validation_detail
from server.settings import Settings


def load_settings(argv: list[str] | None = None) -> Settings:
    """Flags over environment over defaults; a bad value exits with one line naming it (code 2)."""
    try:
        return CliApp.run(Settings, cli_args=sys.argv[1:] if argv is None else argv)
    except ValidationError as err:
        print(f"error: {validation_detail(err, Settings).removeprefix('(root): ')}", file=sys.stderr)
    except SettingsError as err:
        print(f"error: {err}", file=sys.stderr)
    raise SystemExit(2)


# Kernel send buffer of each connection (inherited from the listening socket). Autotuning on loopback
# grows it past a megabyte, i.e. seconds of stale frames queued for a slow client before it drops any;
# 64 KiB (the kernel doubles it) still carries 20 Hz frames across a 100 ms round trip.
SNDBUF = 64 * 1024
# SIGTERM: clients are told and their streams end at once; what is left gets this long, the workers 2 s
# more (server/engine.py), so the process is gone within 5 s.
SHUTDOWN_GRACE_S = 2
NOTICE_FLUSH_S = 0.2   # the shutdown notice goes out before uvicorn starts closing sockets


class RedactTokens(logging.Filter):
    """uvicorn logs websocket paths; their ?token=... is a control token and must not reach the log."""
    TOKEN = re.compile(r"(token=)[^&\s\"']+")

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(self.TOKEN.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args)
        if isinstance(record.msg, str):
            record.msg = self.TOKEN.sub(r"\1***", record.msg)
        return True


def bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SNDBUF)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def main(argv: list[str] | None = None) -> int:
    settings = load_settings(argv)
    logging.basicConfig(level=settings.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    log = logging.getLogger("server")
    host = settings.host
    try:
        sock = bind(host, settings.port)
    except OSError as err:
        port = settings.port
        if err.errno == errno.EADDRINUSE:
            print(f"error: port {port} on {host} is already in use; stop the other server or pick "
                  f"another port (--port {port + 1}, or PORT={port + 1} make run)", file=sys.stderr)
        else:
            print(f"error: cannot listen on {host}:{port}: {err.strerror or err}", file=sys.stderr)
        return 2

    import uvicorn

    from server.app import create_app
    settings = settings.model_copy(update={"port": sock.getsockname()[1]})   # the real port (--port 0)
    generated = settings.instructor_token is None
    if generated:      # an instructor station is always possible: a fresh token, printed below (only there)
        import secrets
        settings = settings.model_copy(update={"instructor_token": secrets.token_urlsafe(18)})
    app = create_app(settings)
    port = settings.port
    shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host

    # ws_max_size is the protocol's cap (beyond it the connection closes, 1009); below it a message over
    # server.limits.MAX_WS_MESSAGE gets an error reply and the connection stays.
    config = uvicorn.Config(app, log_level=settings.log_level, ws_max_size=1 << 20, ws_ping_interval=20.0,
                            ws_ping_timeout=20.0, timeout_graceful_shutdown=SHUTDOWN_GRACE_S, access_log=False)
    server = uvicorn.Server(config)
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logging.getLogger(name).addFilter(RedactTokens())

    original_startup = server.startup

    async def startup(sockets=None):
        await original_startup(sockets=sockets)
        if server.started:
            viewer = app.state.services.viewer
            view = f", 3D view http://{shown}:{viewer.port}/" if viewer is not None else ""
            where = f" (listening on all interfaces, {host})" if shown != host else ""
            log.info("DP console: http://%s:%d/  (API docs http://%s:%d/docs%s; default scenario %s)%s",
                     shown, port, shown, port, view, settings.scenario, where)
            print(f"DP console: http://{shown}:{port}/", flush=True)
            if generated:
                print(f"Instructor: http://{shown}:{port}/instructor.html  token {settings.instructor_token} "
                      "(set one with --instructor-token or DP_INSTRUCTOR_TOKEN)", flush=True)

    server.startup = startup  # type: ignore[method-assign]
    original_exit = server.handle_exit

    def handle_exit(sig, frame):
        # SIGTERM/Ctrl-C: tell every websocket client first and end their streams, so uvicorn's graceful
        # shutdown has no connection left to wait for; the workers stop in the lifespan's end. uvicorn's exit
        # follows NOTICE_FLUSH_S later: started at once, it could close a socket (1012) before its notice went.
        if not server.should_exit and loop is not None and not told[0]:
            told[0] = True

            def tell_then_exit():
                app.state.services.engine.tell_clients(
                    {"type": "notice", "event": "shutdown",
                     "message": "server: shutting down; the console reconnects when it is back"}, True)
                loop.call_later(NOTICE_FLUSH_S, original_exit, sig, frame)
            loop.call_soon_threadsafe(tell_then_exit)
            return
        original_exit(sig, frame)

    told = [False]

    loop = None

    async def serve():
        nonlocal loop
        loop = asyncio.get_running_loop()
        await server.serve(sockets=[sock])

    server.handle_exit = handle_exit  # type: ignore[method-assign]
    # uvicorn re-raises the signal it shut down on, to the handler it found: a quiet one, so a SIGTERM ends
    # with the lines below and exit code 0 instead of death by signal.
    signal.signal(signal.SIGTERM, lambda *_: None)
    try:
        with asyncio.Runner(loop_factory=config.get_loop_factory()) as runner:
            runner.run(serve())
    except KeyboardInterrupt:
        pass
    log.info("stopped")
    logging.shutdown()
    sys.stdout.flush()
    return 0 if server.started else 1


if __name__ == "__main__":
    sys.exit(main())
