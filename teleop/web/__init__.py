"""Teleop from a browser: the arm in viser, held keys over a websocket, one port.

``python -m teleop --web`` serves the page; :class:`WebView` is the view, the
command source is :class:`teleop.devices.browser.BrowserSource`.
"""

from .access import DEFAULT_BIND, AccessPolicy, BindAddressError, parse_bind
from .gateway import CONTROL_PATH, Gateway, WebServerError
from .view import WebView, run_web

__all__ = [
    "CONTROL_PATH",
    "DEFAULT_BIND",
    "AccessPolicy",
    "BindAddressError",
    "Gateway",
    "WebServerError",
    "WebView",
    "parse_bind",
    "run_web",
]
