"""The UDP transport shell: addresses, draining, sends that never raise; the real-time fallback."""

from __future__ import annotations

import socket

import pytest

from common.errors import ConfigError, EnvironmentFailure
from common.runtime.realtime import try_realtime
from common.wire.udp_endpoint import UdpEndpoint, parse_address

pytestmark = pytest.mark.realtime


def test_parse_address() -> None:
    assert parse_address("127.0.0.1:47000", "--bind") == ("127.0.0.1", 47000)
    for bad in ("127.0.0.1", ":1", "host:0", "host:70000", "host:x"):
        with pytest.raises(ConfigError, match="--bind .* is not HOST:PORT"):
            parse_address(bad, "--bind")


def test_drain_send_and_errors_never_raise() -> None:
    a = UdpEndpoint(("127.0.0.1", 0), ("127.0.0.1", 9))
    b = UdpEndpoint(("127.0.0.1", 0), a.sock.getsockname())
    a.peer = b.sock.getsockname()
    for i in range(5):
        a.send(bytes([i]))
    import time
    time.sleep(0.05)
    assert b.receive_all() == [bytes([i]) for i in range(5)] and b.receive_all() == []
    assert a.sent == 5 and b.received == 5
    b.close()
    for _ in range(3):  # the peer is gone: ICMP errors come back, and are only counted
        a.send(b"x")
        time.sleep(0.01)
    assert a.receive_all() == [] and a.sent + a.send_errors == 8
    a.close()


def test_a_port_in_use_is_an_environment_failure() -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    with pytest.raises(EnvironmentFailure, match="cannot bind"):
        UdpEndpoint(s.getsockname(), ("127.0.0.1", 9))
    s.close()


def test_realtime_request_reports_what_took_effect() -> None:
    got = try_realtime(None, None)
    assert got == {"policy": "SCHED_OTHER", "priority": 0, "cpu": None}
