"""python -m server [--host 127.0.0.1] [--port 8000] [--scenario training] ...

Binds the socket itself (so a busy port is one clear line and exit code 2, and --port 0 picks a free
port), then runs uvicorn on it. The log line "DP console: http://HOST:PORT/" names the real port.
"""
from __future__ import annotations

import argparse
import errno
import logging
import os
import re
import socket
import sys
from pathlib import Path


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from sim.config import scenario_names
    p = argparse.ArgumentParser(prog="python -m server", description="Cybership II DP console and simulator server")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: loopback only)")
    p.add_argument("--port", type=int, default=8000, help="HTTP port of the console and API (0 = any free port)")
    p.add_argument("--scenario", default="training", choices=scenario_names(),
                   help="default scenario of a new session (default: training)")
    p.add_argument("--viser-port", type=int, default=8080,
                   help="port of the 3D view (viser moves to the next free one if busy; 0 = any free port)")
    p.add_argument("--no-viser", action="store_true", help="do not start the 3D view")
    p.add_argument("--hdri", default=None, choices=("apartment", "city", "dawn", "forest", "lobby", "night", "park",
                                                    "studio", "sunset", "warehouse"),
                   help="viser environment map; off by default (it stalls software WebGL for seconds)")
    p.add_argument("--max-sessions", type=int, default=100, help="session limit (429 beyond it)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="session worker processes (default: the cores, at most 2)")
    p.add_argument("--worker-mode", choices=("process", "thread"), default="process", help=argparse.SUPPRESS)
    p.add_argument("--allow-origin", action="append", default=[],
                   help="extra websocket Origin to accept (repeatable); by default only the same host")
    p.add_argument("--idle-timeout", type=float, default=1800.0,
                   help="remove a session after this many seconds without clients or commands (0 = never)")
    p.add_argument("--presets-file", type=Path, default=None, help="keep saved gain presets in this JSON file")
    p.add_argument("--no-dp", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    args = p.parse_args(argv)
    for name in ("port", "viser_port"):
        v = getattr(args, name)
        if not 0 <= v <= 65535:
            p.error(f"--{name.replace('_', '-')}: {v} is outside the allowed range [0, 65535]")
    if args.max_sessions < 1:
        p.error("--max-sessions: must be at least 1")
    return args


# Kernel send buffer of each connection (inherited from the listening socket). Autotuning on loopback
# grows it past a megabyte, i.e. seconds of stale frames queued for a slow client before it drops any;
# 64 KiB (the kernel doubles it) still carries 20 Hz frames across a 100 ms round trip.
SNDBUF = 64 * 1024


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
    args = parse_args(argv)
    level = args.log_level.upper()
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    log = logging.getLogger("server")
    try:
        sock = bind(args.host, args.port)
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            print(f"error: port {args.port} on {args.host} is already in use; stop the other server or pick "
                  f"another port (--port {args.port + 1}, or PORT={args.port + 1} make run)", file=sys.stderr)
        else:
            print(f"error: cannot listen on {args.host}:{args.port}: {err.strerror or err}", file=sys.stderr)
        return 2

    import uvicorn

    from server.app import Settings, create_app
    settings = Settings(host=args.host, port=sock.getsockname()[1], scenario=args.scenario,
                        max_sessions=args.max_sessions, workers=args.workers, worker_mode=args.worker_mode,
                        viser=not args.no_viser, viser_port=args.viser_port, viser_hdri=args.hdri,
                        allowed_origins=tuple(args.allow_origin), idle_timeout=args.idle_timeout,
                        presets_file=args.presets_file, use_dp=not args.no_dp, log_level=level)
    app = create_app(settings)
    port = settings.port
    shown = "127.0.0.1" if args.host in ("0.0.0.0", "::", "") else args.host

    config = uvicorn.Config(app, log_level=args.log_level, ws_max_size=1 << 16, ws_ping_interval=20.0,
                            ws_ping_timeout=20.0, timeout_graceful_shutdown=3, access_log=False)
    server = uvicorn.Server(config)
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logging.getLogger(name).addFilter(RedactTokens())

    original_startup = server.startup

    async def startup(sockets=None):
        await original_startup(sockets=sockets)
        if server.started:
            viewer = app.state.ui.get("viewer")
            view = f", 3D view http://{shown}:{viewer.port}/" if viewer is not None else ""
            where = f" (listening on all interfaces, {args.host})" if shown != args.host else ""
            log.info("DP console: http://%s:%d/  (API docs http://%s:%d/docs%s; default scenario %s)%s",
                     shown, port, shown, port, view, args.scenario, where)
            print(f"DP console: http://{shown}:{port}/", flush=True)

    server.startup = startup  # type: ignore[method-assign]
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    return 0 if server.started else 1


if __name__ == "__main__":
    sys.exit(main())
