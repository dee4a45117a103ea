"""Who may do what at the operator console (no rclpy, no aiohttp).

:func:`is_loopback`, :func:`token_required`, :func:`token_ok` (constant time),
:func:`host_allowed` / :func:`origin_allowed` (DNS rebinding and cross-site websocket requests
from another page in the same browser). docs/console.md says why each check is there.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
from typing import Any

__all__ = [
    "host_allowed",
    "is_loopback",
    "new_token",
    "origin_allowed",
    "token_ok",
    "token_required",
]


def is_loopback(bind: str) -> bool:
    """True if ``bind`` (an address or ``localhost``) only accepts connections from this host."""
    b = bind.strip().strip("[]")
    if b.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(b).is_loopback
    except ValueError:
        return False  # a host name: treat as a network address


def token_required(bind: str, token: str | None) -> bool:
    """A token is needed for control actions when the page is reachable from a network, or
    when one was given explicitly."""
    return bool(token) or not is_loopback(bind)


def new_token() -> str:
    """A fresh random token (192 bits, URL-safe)."""
    return secrets.token_urlsafe(24)


def token_ok(expected: str | None, given: Any) -> bool:
    """``given`` equals ``expected`` (constant-time compare); always True if none expected."""
    if not expected:
        return True
    if not isinstance(given, str):
        return False
    return hmac.compare_digest(expected.encode("utf-8"), given.encode("utf-8"))


def _host_name(host: str) -> str:
    """The name part of a Host header value (``[::1]:8080`` -> ``::1``)."""
    h = host.strip()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h[1:]
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def host_allowed(host: str | None, bind: str) -> bool:
    """Whether an HTTP ``Host`` header may be served.

    Bound to loopback, only loopback names are accepted: a page of another site that a DNS
    rebinding attack pointed at 127.0.0.1 sends its own host name and is refused. Bound to a
    network, any host is served (viewing may stay open; control needs the token).
    """
    if not is_loopback(bind):
        return True
    if not host:
        return False
    return is_loopback(_host_name(host))


def origin_allowed(origin: str | None, host: str | None) -> bool:
    """Whether a websocket handshake's ``Origin`` may connect: absent (not a browser, e.g. a
    script or a test) or the console's own origin (``http://<Host>``). A page of another site
    open in the same browser is refused."""
    if origin is None:
        return True
    if not host:
        return False
    return origin.strip().lower() in (f"http://{host.strip().lower()}",
                                      f"https://{host.strip().lower()}")
