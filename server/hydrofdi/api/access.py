"""Who may write and which pages may connect: the API token and the Origin check.

:class:`AccessGuard` is a pure ASGI middleware in front of every route:

- **Writes** (any HTTP method but GET, HEAD and OPTIONS: starting and
  stopping streams, switching detectors, uploads, deleting analyses) need
  ``Authorization: Bearer <HYDROFDI_API_TOKEN>`` when a token is set (401
  otherwise). The ingest socket needs the token as ``?token=`` or the same
  header; ``HYDROFDI_INGEST_TOKEN``, when set, is accepted there as well.
  Reads (GET, the viewer sockets) need nothing.
- **Host**: every request (reads too) must be addressed to a name this
  server answers to: an IP address, ``localhost``, this machine's own name,
  or one of ``HYDROFDI_ALLOWED_HOSTS`` (400 otherwise). A page of
  ``evil.example`` whose name an attacker re-points at this server (DNS
  rebinding) sends ``Host: evil.example``, and so gets nothing; its Origin
  matches its Host, so the Origin check alone would let it through.
- **Origin**: a request that carries an ``Origin`` header comes from a web
  page. A write or a WebSocket from a page is let through only when that
  origin is the server's own (the ``Host`` the request was sent to) or one
  of ``HYDROFDI_ALLOWED_ORIGINS`` (403 otherwise). This is what stops a
  foreign page's "simple" CORS upload or its WebSockets, token or not. A
  request without an ``Origin`` comes from a non-browser client (a rig, curl,
  a script) and is let through (it still needs the token). A request with
  more than one ``Origin`` header is refused (403): which one a browser
  meant cannot be told.

A refused WebSocket is answered at the handshake with an HTTP status and a
``{"detail"}`` body (the denial-response extension; without it, 403).

It also leaves, in the scope of every WebSocket, the server's own ``send``
under :data:`RAW_SEND`, from which ``hydrofdi.api.ws`` can reach the
connection's transport and abort it (a stalled client's socket whose close
cannot be delivered).

:func:`exposure_problem` is the start-up check: a server listening beyond the
loopback without a token refuses to start unless ``HYDROFDI_ALLOW_OPEN=1``;
:func:`foxglove_exposure_problem` is the same for Foxglove live's address.
"""

from __future__ import annotations

import contextlib
import functools
import hmac
import ipaddress
import socket
from urllib.parse import parse_qs

import orjson
from starlette.types import ASGIApp, Receive, Scope, Send

from hydrofdi.config import Settings

RAW_SEND = "hydrofdi.raw_send"
READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
INGEST_PREFIX = "/ws/ingest/"


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", ())}


def _equal(given: str, expected: str) -> bool:
    return hmac.compare_digest(given.encode(), expected.encode())


class AccessGuard:
    """See the module docstring; ``settings`` give the tokens and the allowed origins."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings
        self.allowed = frozenset(settings.allowed_origins)
        self.hosts = frozenset(settings.allowed_hosts) | own_names()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] in ("http", "websocket"):
            problem = self.host_problem(_headers(scope).get("host"))
            if problem and scope["type"] == "http":
                await _respond(send, 400, problem, {"type": "http.response.start"}, "http.response.body")
                return
            if problem:
                await _deny(scope, receive, send, 400, problem)
                return
        if scope["type"] == "http":
            refusal = self._http_refusal(scope)
            if refusal is not None:
                await _respond(send, *refusal, {"type": "http.response.start"}, "http.response.body")
                return
        elif scope["type"] == "websocket":
            scope[RAW_SEND] = send
            refusal = self._ws_refusal(scope)
            if refusal is not None:
                await _deny(scope, receive, send, *refusal)
                return
        await self.app(scope, receive, send)

    # ---------------------------------------------------------------- the rules
    def host_problem(self, host_header: str | None) -> str | None:
        """Why a request addressed to ``host_header`` is refused (None when it is one of ours)."""
        if host_header is None:
            return None  # HTTP/1.0 without Host: not a browser, which always sends it
        name = host_name(host_header)
        if (not name or is_ip_address(name) or name in self.hosts or "*" in self.hosts
                or any(name.endswith(pattern[1:]) for pattern in self.hosts if pattern.startswith("*."))):
            return None
        return (f"this server does not answer to the name {name!r} (a page whose name was pointed at "
                "this server, or a proxy that passes its own name): add it to HYDROFDI_ALLOWED_HOSTS "
                "to allow it")

    def origin_problem(self, scope: Scope, headers: dict[str, str]) -> str | None:
        """Why the page this request comes from may not make it (None when it may)."""
        origin = headers.get("origin")
        if origin is None:
            return None  # not a browser page
        if sum(1 for key, _ in scope.get("headers", ()) if key.lower() == b"origin") > 1:
            return "a request with more than one Origin header is refused: send one"
        origin = origin.strip().rstrip("/").lower()
        host = headers.get("host", "").strip().lower()
        own = origin.partition("://")[2] == host and bool(host)
        if own or origin in self.allowed or "*" in self.allowed:
            return None
        return (f"a page from {origin} may not use this server (its own origin is {host or 'unknown'}); "
                "add the page's origin to HYDROFDI_ALLOWED_ORIGINS to allow it")

    def headers_origin_problem(self, headers: list[tuple[str, str]]) -> str | None:
        """:meth:`origin_problem` of a request given by its header lines (another port's, Foxglove live's)."""
        scope = {"headers": [(k.encode("latin-1"), v.encode("latin-1")) for k, v in headers]}
        return self.origin_problem(scope, _headers(scope))

    def _http_refusal(self, scope: Scope) -> tuple[int, str] | None:
        if scope.get("method", "GET").upper() in READ_METHODS:
            return None
        headers = _headers(scope)
        problem = self.origin_problem(scope, headers)
        if problem:
            return 403, f"cross-origin write refused: {problem}"
        token = self.settings.api_token
        if token and not _equal(_bearer(headers), token):
            return 401, ("this server needs Authorization: Bearer <token> for every write "
                         "(POST, PUT, DELETE, uploads): the HYDROFDI_API_TOKEN it was started with")
        return None

    def _ws_refusal(self, scope: Scope) -> tuple[int, str] | None:
        headers = _headers(scope)
        problem = self.origin_problem(scope, headers)
        if problem:
            return 403, f"WebSocket refused: {problem}"
        if not scope.get("path", "").startswith(INGEST_PREFIX):
            return None
        tokens = [t for t in (self.settings.api_token, self.settings.ingest_token) if t]
        if not tokens:
            return None
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        given = [*query.get("token", [])[:1], _bearer(headers)]
        if any(_equal(g, t) for g in given if g for t in tokens):
            return None
        names = " or ".join(n for n, t in (("HYDROFDI_API_TOKEN", self.settings.api_token),
                                          ("HYDROFDI_INGEST_TOKEN", self.settings.ingest_token)) if t)
        return 401, f"this server needs ?token=... (or Authorization: Bearer ...) for ingest: {names}"


def _bearer(headers: dict[str, str]) -> str:
    scheme, _, value = headers.get("authorization", "").partition(" ")
    return value.strip() if scheme.lower() == "bearer" else ""


async def _respond(send: Send, status: int, detail: str, start: dict, body_type: str) -> None:
    body = orjson.dumps({"detail": detail})
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    if status == 401:
        headers.append((b"www-authenticate", b"Bearer"))
    await send({**start, "status": status, "headers": headers})
    await send({"type": body_type, "body": body})


async def _deny(scope: Scope, receive: Receive, send: Send, status: int, detail: str) -> None:
    """Refuse a WebSocket at the handshake: ``status`` with a ``{"detail"}`` body when the server
    can send one (else a plain 403)."""
    message = await receive()
    if message["type"] != "websocket.connect":
        return
    if "websocket.http.response" in scope.get("extensions", {}):
        await _respond(send, status, detail, {"type": "websocket.http.response.start"},
                       "websocket.http.response.body")
    else:
        await send({"type": "websocket.close", "code": 1008, "reason": detail[:120]})


def host_name(host_header: str) -> str:
    """The name of a ``Host`` header without its port, lower case: ``[::1]:80`` gives ``::1``."""
    value = host_header.strip().lower()
    if value.startswith("["):
        return value[1:].partition("]")[0]
    name = value.rpartition(":")[0] if value.count(":") == 1 else value
    return name.rstrip(".")


def is_ip_address(name: str) -> bool:
    """Whether ``name`` is an IPv4 or IPv6 address (no DNS name can be re-pointed at those)."""
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


@functools.cache
def own_names() -> frozenset[str]:
    """``localhost`` and this machine's own names: the names a browser on the lab's network uses."""
    names = {"localhost", "*.localhost", socket.gethostname().lower()}
    with contextlib.suppress(OSError):
        names.add(socket.getfqdn().lower())
    return frozenset(n.rstrip(".") for n in names if n)


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or name to listen on) is the loopback only."""
    name = host.strip().strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False  # another name, or "" (every interface)


def exposure_problem(host: str, settings: Settings) -> str | None:
    """Why the server must not start listening on ``host`` (None when it may)."""
    if is_loopback(host) or settings.api_token or settings.allow_open:
        return None
    return (f"refusing to listen on {host or 'every interface'} without an API token: anyone who can "
            "reach this address could start and stop streams, switch detectors and upload. Set "
            "HYDROFDI_API_TOKEN (docker compose: in .env, see .env.example), listen on 127.0.0.1, or set "
            "HYDROFDI_ALLOW_OPEN=1 to run open on purpose")


def foxglove_exposure_problem(settings: Settings) -> str | None:
    """Why Foxglove live must not listen on ``HYDROFDI_FOXGLOVE_HOST`` (None when it may)."""
    host = settings.foxglove_host
    if not settings.foxglove_port or exposure_problem(host, settings) is None:
        return None
    return (f"refusing to serve Foxglove live on {host or 'every interface'} without an API token: anyone "
            "who can reach this address could read every stream. Set HYDROFDI_API_TOKEN (docker compose: in "
            ".env, see .env.example), HYDROFDI_FOXGLOVE_HOST=127.0.0.1, HYDROFDI_FOXGLOVE_PORT=0 to turn "
            "Foxglove live off, or HYDROFDI_ALLOW_OPEN=1 to run open on purpose")
