"""Who may reach the workbench server: pages of its own origin that hold its token.

The workbench drives the planner and writes files, so another web page open in the same browser must
not be able to connect to it (cross-site websocket hijacking), nor a page on a rebound DNS name
(DNS rebinding), nor another local user. Every HTTP request and websocket handshake passes
`Gatekeeper.check` first:

- the Host header must name this machine: a loopback name, the bound host, or (bound to every
  interface) an IP literal or the machine's host name; a rebound DNS name is refused;
- an Origin header, when present (browsers always send one on a websocket handshake), must be the
  server's own (`http://` + Host); non-browser clients send none;
- unless the server runs without one, the token must come with the request: `?token=` in the URL
  (the page sets an HttpOnly, SameSite=Strict cookie from it, as Jupyter does) or that cookie (the
  viser client's websocket URL drops the query, so its handshake carries the cookie).

Refusals are HTTP 403 with a one-line reason. viser 1.1.1 serves its page and websocket on one port
through `websockets.asyncio.server.serve(process_request=...)` and has no hook for it, so
`start_server` interposes one: while it constructs the ViserServer, `serve` is a subclass that puts
the gatekeeper in front of viser's own `process_request`; the original is restored before
`start_server` returns, and a server that was not built through it is refused (fail closed).
"""

from __future__ import annotations

import contextlib
import hmac
import http
import io
import ipaddress
import secrets
import socket
import threading
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from urllib.parse import parse_qs, urlsplit

import websockets.asyncio.server

TOKEN_PARAMETER = "token"
COOKIE_PREFIX = "mcplan_token"
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
WILDCARD_HOSTS = frozenset({"", "0.0.0.0", "::"})
TOKEN_BYTES = 32                      # 256 bits, url-safe base64 (43 characters)

_install_lock = threading.Lock()      # one ViserServer constructed under the interposed serve at a time


def new_token() -> str:
    return secrets.token_urlsafe(TOKEN_BYTES)


def host_name(host_header: str) -> str:
    """The host part of a Host header or URL netloc, lower case, without port or IPv6 brackets."""
    text = host_header.strip().lower()
    if text.startswith("["):
        return text[1:].partition("]")[0]
    return text.rpartition(":")[0] if text.count(":") == 1 else text


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


@dataclass(frozen=True)
class Gatekeeper:
    """The access rules of one server: allowed host names, and its token (None: no token needed)."""

    token: str | None
    hosts: frozenset[str]
    any_ip: bool = False      # bound to every interface: accept an IP literal in Host (LAN access by address)

    @classmethod
    def for_bind(cls, host: str, token: str | None) -> "Gatekeeper":
        hosts = set(LOOPBACK_NAMES)
        wildcard = host in WILDCARD_HOSTS
        if wildcard:
            hosts.add(socket.gethostname().lower())
        else:
            hosts.add(host_name(host) if host.startswith("[") else host.lower())
        return cls(token=token, hosts=frozenset(hosts), any_ip=wildcard)

    def host_allowed(self, host_header: str) -> bool:
        name = host_name(host_header)
        return name in self.hosts or (self.any_ip and _is_ip(name))

    def url(self, host: str, port: int) -> str:
        """The URL to open in a browser (with the token)."""
        shown = "127.0.0.1" if host in WILDCARD_HOSTS else (f"[{host}]" if ":" in host else host)
        query = f"/?{TOKEN_PARAMETER}={self.token}" if self.token else "/"
        return f"http://{shown}:{port}{query}"

    def token_in(self, request) -> tuple[bool, bool]:
        """(token valid, it came in the URL's query) for a websockets Request."""
        if self.token is None:
            return True, False
        query = parse_qs(urlsplit(request.path).query).get(TOKEN_PARAMETER, [])
        if any(hmac.compare_digest(value.encode(), self.token.encode()) for value in query):
            return True, True
        for header in request.headers.get_all("Cookie"):
            cookies = SimpleCookie()
            try:
                cookies.load(header)
            except CookieError:
                continue
            for name, morsel in cookies.items():
                if name.startswith(COOKIE_PREFIX) and hmac.compare_digest(morsel.value.encode(), self.token.encode()):
                    return True, False
        return False, False

    def refusal(self, request) -> str | None:
        """Why `request` is refused, or None when it may pass."""
        host = request.headers.get("Host", "")
        if not self.host_allowed(host):
            return f"refused: Host {host!r} is not this workbench's (DNS rebinding?)"
        origin = request.headers.get("Origin")
        if origin is not None and origin.lower() != f"http://{host.lower()}":
            return f"refused: cross-origin request from {origin!r}"
        if not self.token_in(request)[0]:
            return "refused: this workbench needs its token; open the URL that `mcplan serve` printed"
        return None

    def cookie(self, host_header: str) -> str:
        """The Set-Cookie value; named by port, since cookies are shared by every port of a host."""
        port = host_header.rpartition(":")[2] if not host_header.endswith("]") else ""
        name = f"{COOKIE_PREFIX}_{port}" if port.isdigit() else COOKIE_PREFIX
        return f"{name}={self.token}; HttpOnly; SameSite=Strict; Path=/"

    def wrap(self, inner):
        """A websockets `process_request` that checks first, then runs viser's `inner` (may be None)."""

        def process_request(connection, request):
            reason = self.refusal(request)
            if reason is not None:
                return connection.respond(http.HTTPStatus.FORBIDDEN, reason + "\n")
            response = inner(connection, request) if inner is not None else None
            if response is not None and self.token is not None and self.token_in(request)[1]:
                response.headers["Set-Cookie"] = self.cookie(request.headers.get("Host", ""))
            return response

        return process_request


@dataclass(frozen=True)
class GuardedServer:
    """A running ViserServer behind a Gatekeeper, and the URL to open."""

    server: object            # viser.ViserServer
    gatekeeper: Gatekeeper
    url: str


def start_server(host: str, port: int, token: str | None) -> GuardedServer:
    """Start a ViserServer on `host`:`port` (0: any free port) whose every request passes a
    Gatekeeper; `token` from `new_token()`, or None to serve without one (`mcplan serve --no-token`).
    viser's own banner (a URL without the token) is not printed: print `GuardedServer.url`.
    """
    import viser

    gatekeeper = Gatekeeper.for_bind(host, token)
    original = websockets.asyncio.server.serve
    installed = []

    class GuardedServe(original):
        def __init__(self, handler, *args, process_request=None, **kwargs):
            installed.append(True)
            super().__init__(handler, *args, process_request=gatekeeper.wrap(process_request), **kwargs)

    with _install_lock:
        websockets.asyncio.server.serve = GuardedServe
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                server = viser.ViserServer(host=host, port=port)
        finally:
            websockets.asyncio.server.serve = original
    if not installed:
        server.stop()
        raise RuntimeError("viser did not start through websockets.asyncio.server.serve: the workbench's access check "
                           "could not be installed (a viser other than 1.1.1?)")
    return GuardedServer(server=server, gatekeeper=gatekeeper, url=gatekeeper.url(host, server.get_port()))
