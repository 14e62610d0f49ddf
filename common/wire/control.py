"""The client side of a node's control socket: one UDP datagram out, one JSON reply back (the netem
shim's ``tdpa netem set``, the operator's ``tdpa operator switch``)."""

from __future__ import annotations

import json
import socket

from common.errors import EnvironmentFailure, RemoteError
from common.wire.udp_endpoint import parse_address


def control_request(control: str, payload: bytes, *, timeout_s: float, who: str) -> dict:
    """Send ``payload`` to the control socket at ``control`` (HOST:PORT) and return its JSON reply; an
    EnvironmentFailure when ``who`` does not answer within ``timeout_s`` [s], a RemoteError for a reply
    that is not a JSON object."""
    address = parse_address(control, "--control")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(timeout_s)
        try:
            sock.sendto(payload, address)
            data = sock.recv(65535)
        except (TimeoutError, OSError):
            raise EnvironmentFailure(f"no {who} answered on {control} within {timeout_s:g} s") from None
    try:
        reply = json.loads(data)
    except ValueError:
        raise RemoteError(f"the {who} on {control} answered something that is not JSON") from None
    if not isinstance(reply, dict):
        raise RemoteError(f"the {who} on {control} answered {type(reply).__name__}, not an object")
    return reply
