"""The one port the browser talks to: the page, its control socket, and viser behind it.

viser serves its client and scene over a websocket on an internal loopback port. The
gateway is what listens on the user's address: it checks the token and the websocket
origin (:mod:`teleop.web.access`), serves viser's page with our page script inserted,
takes the page's control socket (``/teleop/control``, fed to
:class:`~teleop.devices.browser.BrowserControl`) and relays every other websocket to
viser unchanged. One port is all an SSH tunnel has to forward.
"""

from __future__ import annotations

import asyncio
import http
import itertools
import json
import pathlib
import threading
import urllib.request

from websockets.asyncio.client import connect
from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from controller.exceptions import TeleopIKError

from ..devices.browser import BrowserControl
from .access import AccessPolicy, same_origin

CONTROL_PATH = "/teleop/control"
PAGE_SCRIPT = pathlib.Path(__file__).with_name("page.js")
MAX_CONNECTIONS = 32
"""Open websockets at once (control and scene; a page opens one of each)."""
ROLE_PERIOD = 0.05
"""How often the gateway checks whether a page's role changed [s]."""


class WebServerError(TeleopIKError):
    """The web page cannot be served (port taken, address not on this machine)."""


def page_html(viser_html: bytes, page_script: str) -> bytes:
    """The viser page with our page script inserted before ``</head>``."""
    marker = b"</head>"
    if marker not in viser_html:
        raise WebServerError("viser's page has no </head>; check the viser version (>= 1.0)")
    tag = f"<script>{page_script}</script>".encode()
    return viser_html.replace(marker, tag + marker, 1)


class Gateway:
    """Serve the page on ``host:port`` in a background thread; relay scenes to viser."""

    def __init__(
        self,
        host: str,
        port: int,
        viser_port: int,
        control: BrowserControl,
        policy: AccessPolicy,
    ):
        self.host = host
        self.port = port
        self.viser_port = viser_port
        self.control = control
        self.policy = policy
        self.refused = 0
        """Requests and websockets refused (token, origin, connection cap)."""
        self._ids = itertools.count()
        self._open = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._html = b""

    # Lifecycle.
    def start(self) -> None:
        """Bind and serve; raise WebServerError if the address or port cannot be used."""
        with urllib.request.urlopen(f"http://127.0.0.1:{self.viser_port}/", timeout=10) as r:
            self._html = page_html(r.read(), PAGE_SCRIPT.read_text())
        self._thread = threading.Thread(target=self._run, name="web-gateway", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self._error is not None:
            raise WebServerError(
                f"cannot serve the page on {self.host}:{self.port} ({self._error}); "
                "pick another --port or --bind"
            )

    def stop(self) -> None:
        """Close every connection and the listener (idempotent)."""
        if self._loop is not None and self._stop is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
            self._thread.join(timeout=5.0)
            self._thread = None

    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._serve())
        except BaseException as exc:
            self._error = exc
            self._ready.set()
        finally:
            self._loop.close()

    async def _serve(self) -> None:
        self._stop = asyncio.Event()
        async with serve(
            self._handle,
            self.host,
            self.port,
            process_request=self._process_request,
            select_subprotocol=lambda _conn, offered: next(
                (p for p in offered if p.startswith("viser-v")), None
            ),
            max_size=50 * 1024 * 1024,
            compression=None,
        ) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stop.wait()
            server.close(close_connections=True)

    # HTTP and the opening handshake.
    def _process_request(self, conn: ServerConnection, request: Request) -> Response | None:
        headers = request.headers
        if not self.policy.allows(request.path, headers.get("Cookie")):
            self.refused += 1
            return conn.respond(
                http.HTTPStatus.FORBIDDEN, "Forbidden: open the URL with the token printed.\n"
            )
        if headers.get("Upgrade", "").lower() == "websocket":
            if not same_origin(headers.get("Origin"), headers.get("Host")):
                self.refused += 1
                return conn.respond(http.HTTPStatus.FORBIDDEN, "Forbidden: cross-origin.\n")
            if self._open >= MAX_CONNECTIONS:
                self.refused += 1
                return conn.respond(http.HTTPStatus.SERVICE_UNAVAILABLE, "Too many clients.\n")
            return None
        path = request.path.partition("?")[0]
        if path not in ("/", "/index.html"):
            return conn.respond(http.HTTPStatus.NOT_FOUND, "Not found.\n")
        response_headers = Headers(
            [
                ("Content-Type", "text/html; charset=utf-8"),
                ("Content-Length", str(len(self._html))),
                ("Cache-Control", "no-store"),
            ]
        )
        cookie = self.policy.set_cookie()
        if cookie:
            response_headers["Set-Cookie"] = cookie
        return Response(http.HTTPStatus.OK, "OK", response_headers, self._html)

    # Websockets.
    async def _handle(self, conn: ServerConnection) -> None:
        self._open += 1
        try:
            if conn.request is not None and conn.request.path.startswith(CONTROL_PATH):
                await self._control(conn)
            else:
                await self._relay(conn)
        finally:
            self._open -= 1

    async def _control(self, conn: ServerConnection) -> None:
        client_id = next(self._ids)
        self.control.connect(client_id)
        role_task = asyncio.create_task(self._send_roles(conn, client_id))
        try:
            async for raw in conn:
                try:
                    message = json.loads(raw)
                except (TypeError, ValueError):
                    message = None
                self.control.receive(client_id, message)
        except ConnectionClosed:
            pass
        finally:
            self.control.disconnect(client_id)
            role_task.cancel()

    async def _send_roles(self, conn: ServerConnection, client_id: int) -> None:
        sent = None
        while True:
            role = self.control.role(client_id)
            if role != sent:
                await conn.send(json.dumps({"type": "role", "role": role}))
                sent = role
            await asyncio.sleep(ROLE_PERIOD)

    async def _relay(self, conn: ServerConnection) -> None:
        offered = [conn.subprotocol] if conn.subprotocol else []
        try:
            async with connect(
                f"ws://127.0.0.1:{self.viser_port}",
                subprotocols=offered,
                max_size=None,
                compression=None,
                open_timeout=10,
            ) as upstream:
                await asyncio.gather(_pump(conn, upstream), _pump(upstream, conn))
        except (ConnectionClosed, OSError):
            pass


async def _pump(src, dst) -> None:
    """Copy messages from ``src`` to ``dst`` until either closes, then close both."""
    try:
        async for message in src:
            await dst.send(message)
    except ConnectionClosed:
        pass
    finally:
        await dst.close()
        await src.close()
