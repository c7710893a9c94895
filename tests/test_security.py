"""The workbench server refuses other origins, rebound host names and requests without its token,
on the websocket handshake and on plain HTTP (real sockets against a running server)."""

from __future__ import annotations

import http.client

import pytest

viser = pytest.importorskip("viser")
import websockets.asyncio.server  # noqa: E402
from websockets.exceptions import InvalidStatus  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from workbench.security import Gatekeeper, host_name, new_token, start_server  # noqa: E402

PROTOCOL = f"viser-v{viser.__version__}"
EVIL = "http://evil.example"


@pytest.fixture(scope="module")
def guarded():
    original = websockets.asyncio.server.serve
    running = start_server("127.0.0.1", 0, new_token())
    assert websockets.asyncio.server.serve is original   # the interposed serve is gone again
    yield running
    running.server.stop()


@pytest.fixture(scope="module")
def open_server():
    running = start_server("127.0.0.1", 0, None)
    yield running
    running.server.stop()


def port_of(running) -> int:
    return running.server.get_port()


def handshake(running, origin: str | None, query: str = "", cookie: str | None = None):
    """Open the viser websocket as its page would; returns the connection or raises InvalidStatus."""
    headers = {"Cookie": cookie} if cookie else None
    return connect(f"ws://127.0.0.1:{port_of(running)}/{query}", origin=origin, subprotocols=[PROTOCOL],
                   additional_headers=headers, open_timeout=10)


def get(running, path: str = "/", **headers) -> http.client.HTTPResponse:
    connection = http.client.HTTPConnection("127.0.0.1", port_of(running), timeout=10)
    connection.request("GET", path, headers=headers)
    response = connection.getresponse()
    response.body = response.read()
    connection.close()
    return response


def own_origin(running) -> str:
    return f"http://127.0.0.1:{port_of(running)}"


def token_query(running) -> str:
    return f"?token={running.gatekeeper.token}"


def refused(call) -> str:
    with pytest.raises(InvalidStatus) as caught:
        call()
    assert caught.value.response.status_code == 403
    return caught.value.response.body.decode()


def test_printed_url_carries_the_token(guarded):
    assert guarded.url == f"http://127.0.0.1:{port_of(guarded)}/?token={guarded.gatekeeper.token}"
    assert len(guarded.gatekeeper.token) >= 40


def test_websocket_from_another_origin_is_refused_even_with_the_token(guarded):
    assert "cross-origin" in refused(lambda: handshake(guarded, EVIL, token_query(guarded)))


def test_websocket_without_the_token_is_refused(guarded):
    assert "token" in refused(lambda: handshake(guarded, own_origin(guarded)))
    assert "token" in refused(lambda: handshake(guarded, own_origin(guarded), "?token=wrong"))
    assert "token" in refused(lambda: handshake(guarded, None))                 # a non-browser client


def test_websocket_with_the_token_connects(guarded):
    with handshake(guarded, own_origin(guarded), token_query(guarded)) as ws:
        assert ws.subprotocol == PROTOCOL
    cookie = f"other=1; mcplan_token_{port_of(guarded)}={guarded.gatekeeper.token}"
    with handshake(guarded, own_origin(guarded), cookie=cookie) as ws:        # the page's handshake
        assert ws.subprotocol == PROTOCOL


def test_page_needs_the_token_and_sets_the_cookie(guarded):
    assert get(guarded).status == 403
    assert get(guarded, "/?token=wrong").status == 403
    page = get(guarded, "/" + token_query(guarded))
    assert page.status == 200 and b"<html" in page.body
    cookie = page.getheader("Set-Cookie")
    assert cookie.startswith(f"mcplan_token_{port_of(guarded)}={guarded.gatekeeper.token};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    again = get(guarded, "/", Cookie=cookie.split(";")[0])
    assert again.status == 200 and again.getheader("Set-Cookie") is None


def test_page_refuses_other_origins_and_rebound_host_names(guarded):
    assert get(guarded, "/" + token_query(guarded), Origin=EVIL).status == 403
    rebound = get(guarded, "/" + token_query(guarded), Host=f"evil.example:{port_of(guarded)}")
    assert rebound.status == 403 and b"Host" in rebound.body
    assert get(guarded, "/" + token_query(guarded), Host=f"localhost:{port_of(guarded)}").status == 200


def test_without_token_origins_are_still_checked(open_server):
    assert open_server.url == f"http://127.0.0.1:{port_of(open_server)}/"
    with handshake(open_server, own_origin(open_server)) as ws:
        assert ws.subprotocol == PROTOCOL
    assert "cross-origin" in refused(lambda: handshake(open_server, EVIL))
    assert get(open_server).status == 200


def test_host_rules():
    assert host_name("127.0.0.1:8080") == "127.0.0.1" and host_name("[::1]:8080") == "::1"
    assert host_name("LocalHost") == "localhost"
    local = Gatekeeper.for_bind("127.0.0.1", "t")
    assert local.host_allowed("localhost:1") and not local.host_allowed("192.168.1.9:1")
    assert not local.host_allowed("evil.example:1") and not local.host_allowed("")
    every = Gatekeeper.for_bind("0.0.0.0", "t")
    assert every.host_allowed("192.168.1.9:8080") and not every.host_allowed("evil.example:8080")
    assert every.url("0.0.0.0", 8080) == "http://127.0.0.1:8080/?token=t"
