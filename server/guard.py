"""What every request must pass before it reaches a route (an ASGI middleware, `RequestGuard`):

- Host: only the names the server is meant to be reached by (loopback names, --host, --allow-host),
  so a DNS-rebinding page ("evil.example" resolving to 127.0.0.1) is refused, on REST and websockets.
- Origin: a browser's cross-site write (POST, PUT, PATCH, DELETE) is refused as the websocket's is;
  only this host's own pages and --allow-origin may write.
- Bodies: at most --max-body bytes (413), sent as application/json (415), nested at most
  MAX_JSON_DEPTH deep (422), and a JSON object (a bare `null` is not "no body": 422).

Refusals are the API's one error format, {"detail": "<field>: <message>"}.
"""
from __future__ import annotations

import logging
from urllib.parse import urlsplit

from starlette.datastructures import Headers
from starlette.responses import JSONResponse

from server.limits import MAX_JSON_DEPTH, json_too_deep

log = logging.getLogger("server.guard")
LOOPBACK = ("localhost", "127.0.0.1", "::1")
WRITES = frozenset({"POST", "PUT", "PATCH", "DELETE"})
JSON_TYPES = ("application/json",)


def host_name(host: str | None) -> str | None:
    """The name part of a Host header ("[::1]:8000" -> "::1", "Example.org:80" -> "example.org")."""
    if not host:
        return None
    try:
        name = urlsplit("//" + host).hostname
    except ValueError:
        return None
    return name.lower() if name else None


def allowed_hosts(listen_host: str, extra: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Loopback names, the address listened on (unless it is every interface), and the extra names."""
    names = list(LOOPBACK)
    if listen_host not in ("0.0.0.0", "::", ""):
        names.append(listen_host.strip("[]").lower())
    names += [h.lower() for h in extra]
    return tuple(dict.fromkeys(names))


def host_allowed(host: str | None, allowed: tuple[str, ...]) -> bool:
    if "*" in allowed:
        return True
    name = host_name(host)
    return name is not None and name in allowed


def origin_allowed(origin: str | None, host: str | None, allowed: list[str] | tuple[str, ...]) -> bool:
    """Same host only: the Origin's host:port must be the Host the client connected to (or listed).
    With the Host allow-list in front, "same host" can no longer be a rebinding attacker's name."""
    if origin is None:
        return True                       # not a browser (browsers send Origin on websockets and writes)
    if origin in allowed or "*" in allowed:
        return True
    return host is not None and urlsplit(origin).netloc.lower() == host.lower()


class RequestGuard:
    def __init__(self, app, hosts: tuple[str, ...], origins: list[str], max_body: int,
                 large: dict[str, int] | None = None):
        self.app = app
        self.hosts = hosts
        self.origins = list(origins)
        self.max_body = max_body
        self.large = dict(large or {})       # path -> its own body limit (an imported recording)

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = Headers(scope=scope)
        host = headers.get("host")
        if not host_allowed(host, self.hosts):
            log.warning("refused a request for Host %r (not in the allow-list)", host)
            if scope["type"] == "websocket":
                return await send({"type": "websocket.close", "code": 1008, "reason": "host not allowed"})
            return await _refuse(scope, receive, send, 421,
                                 f"Host: {host!r} is not a name this server answers to (allowed: "
                                 f"{', '.join(self.hosts)}; start it with --allow-host NAME to add one)")
        if scope["type"] == "websocket" or scope["method"] not in WRITES:
            return await self.app(scope, receive, send)
        origin = headers.get("origin")
        if not origin_allowed(origin, host, self.origins):
            log.warning("refused a cross-site %s %s from origin %s", scope["method"], scope["path"], origin)
            return await _refuse(scope, receive, send, 403,
                                 f"Origin: {origin} may not write here (only pages of this server; start it "
                                 "with --allow-origin to add one)")
        max_body = self.large.get(scope["path"], self.max_body)
        declared = headers.get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > max_body:
            return await _refuse(scope, receive, send, 413, _too_large(int(declared), max_body))
        has_body = (declared not in (None, "0")) or "chunked" in headers.get("transfer-encoding", "")
        ctype = headers.get("content-type", "").split(";")[0].strip().lower()
        if has_body and ctype not in JSON_TYPES:
            return await _refuse(scope, receive, send, 415,
                                 f"Content-Type: {ctype or 'missing'}: request bodies must be application/json")
        body, more = b"", True
        while more:
            msg = await receive()
            if msg["type"] != "http.request":
                return                                  # the client went away
            body += msg.get("body", b"")
            more = msg.get("more_body", False)
            if len(body) > max_body:
                return await _refuse(scope, receive, send, 413, _too_large(len(body), max_body))
        if body and ctype not in JSON_TYPES:
            return await _refuse(scope, receive, send, 415,
                                 f"Content-Type: {ctype or 'missing'}: request bodies must be application/json")
        if body.strip() == b"null":
            return await _refuse(scope, receive, send, 422, "body: must be a JSON object, got null")
        if json_too_deep(body):
            return await _refuse(scope, receive, send, 422,
                                 f"body: JSON nested deeper than {MAX_JSON_DEPTH} levels")
        sent = False

        async def replay():
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


def _too_large(n: int, limit: int) -> str:
    return f"body: {n} bytes is over the limit of {limit} bytes (allowed range [0, {limit}] bytes)"


async def _refuse(scope, receive, send, status: int, detail: str) -> None:
    await JSONResponse({"detail": detail}, status_code=status)(scope, receive, send)
