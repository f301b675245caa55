"""Who may reach the page: the bind address, the token, and same-origin websockets.

The default bind is 127.0.0.1 (reach it from a laptop through an SSH tunnel) and needs
no token. Any explicit ``--bind`` makes the server print a URL with a random token;
every request and websocket must then carry it, in the ``token`` query parameter or in
the cookie the page sets on its first load. Websockets must also come from the page's
own origin, so another web site open in the same browser cannot drive the arm.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
import urllib.parse
from dataclasses import dataclass
from http.cookies import SimpleCookie

from controller.exceptions import InvalidParameterError

DEFAULT_BIND = "127.0.0.1"
COOKIE = "teleop_token"


class BindAddressError(InvalidParameterError):
    """The --bind address is not an IP address of this machine's form."""


def parse_bind(text: str) -> str:
    """Validate a bind address ("0.0.0.0", "::", "192.168.1.5", "localhost")."""
    if text == "localhost":
        return DEFAULT_BIND
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise BindAddressError(
            f"--bind takes an IP address (127.0.0.1, 0.0.0.0, ::, or this machine's), got {text!r}"
        ) from None


def is_loopback(address: str) -> bool:
    """True for 127.0.0.0/8 and ::1."""
    return ipaddress.ip_address(address).is_loopback


@dataclass(frozen=True)
class AccessPolicy:
    """The token rule for one server."""

    token: str | None
    """None: no token needed (the default loopback bind)."""

    @classmethod
    def for_bind(cls, explicit_bind: bool) -> AccessPolicy:
        """A random token whenever the address was chosen explicitly."""
        return cls(secrets.token_urlsafe(24) if explicit_bind else None)

    def url(self, host: str, port: int) -> str:
        """The URL to open (with the token when one is needed)."""
        if ":" in host:
            host = f"[{host}]"
        query = f"/?token={self.token}" if self.token else "/"
        return f"http://{host}:{port}{query}"

    def allows(self, path: str, cookie_header: str | None) -> bool:
        """True if the request carries the token (query or cookie), or none is needed."""
        if self.token is None:
            return True
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query)
        candidates = list(query.get("token", []))
        if cookie_header:
            cookie = SimpleCookie()
            try:
                cookie.load(cookie_header)
            except Exception:
                cookie = SimpleCookie()
            if COOKIE in cookie:
                candidates.append(cookie[COOKIE].value)
        return any(hmac.compare_digest(c.encode(), self.token.encode()) for c in candidates)

    def set_cookie(self) -> str | None:
        """The Set-Cookie value that lets the page's own websockets carry the token."""
        if self.token is None:
            return None
        return f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"


def same_origin(origin: str | None, host: str | None) -> bool:
    """True if a websocket's Origin header names the Host it connected to.

    A missing Origin (a non-browser client such as a test or a script) is allowed: the
    token, where one is needed, still guards it.
    """
    if origin is None:
        return True
    if host is None:
        return False
    return urllib.parse.urlsplit(origin).netloc.lower() == host.lower()
