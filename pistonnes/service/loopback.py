"""Loopback in the service's two senses: a client connecting from this machine (only
those read ``/metrics``) and an address to listen on that only this machine reaches
(``pistonnes serve`` warns beyond it)."""

from __future__ import annotations

import ipaddress


def is_loopback_address(host: str) -> bool:
    """Whether ``host`` is a loopback IP address (127.0.0.0/8, ::1); a name, or nothing,
    is not (a client's address is always an IP address)."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def listens_on_loopback(host: str) -> bool:
    """Whether a server listening on ``host`` (an IP address or a host name) is reachable
    from this machine alone: a loopback address, or the name ``localhost``."""
    return host == "localhost" or is_loopback_address(host)
