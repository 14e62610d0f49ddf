"""A non-blocking UDP socket with a fixed peer: the transport shell around a core.

Receiving drains whatever is queued; sending never raises (a peer that is not up yet makes the
kernel report ICMP errors, which count as send errors, as losses on a real network would).
"""

from __future__ import annotations

import socket
import struct

from common.errors import ConfigError, EnvironmentFailure

MAX_DATAGRAM = 65535
RECEIVE_BUFFER_BYTES = 4 << 20  # room for a burst of large hostile datagrams without losing our own
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux: the kernel's receive stamp of each datagram
STAMP_SPACE = socket.CMSG_SPACE(16)  # recvmsg's ancillary room for that stamp


def kernel_stamp_ns(ancillary: list) -> int | None:
    """The kernel's receive stamp [ns, CLOCK_REALTIME] in ``recvmsg``'s ancillary data (a socket with
    ``SO_TIMESTAMPNS`` set), None where there is none."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = struct.unpack("<qq", data[:16])
            return sec * 1_000_000_000 + nsec
    return None


def enlarge_receive_buffer(sock: socket.socket, size: int = RECEIVE_BUFFER_BYTES) -> int:
    """Ask for a ``size``-byte receive buffer (beyond net.core.rmem_max where permitted); the size granted."""
    for opt in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if opt is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, size)
            break
        except OSError:  # SO_RCVBUFFORCE needs CAP_NET_ADMIN
            continue
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def resolve(addr: tuple[str, int], what: str) -> tuple[str, int]:
    """``addr`` with its host resolved to an IPv4 address, or a ConfigError naming the option."""
    try:
        return socket.getaddrinfo(addr[0], addr[1], socket.AF_INET, socket.SOCK_DGRAM)[0][4][:2]
    except OSError as exc:
        raise ConfigError(f"{what} {addr[0]}:{addr[1]}: cannot resolve the host ({exc.strerror})") from None


def parse_address(text: str, what: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port), with an error naming the option."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"{what} '{text}' is not HOST:PORT with a port in 1..65535, e.g. 127.0.0.1:47000")
    return host, int(port)


def bind_udp(addr: tuple[str, int], what: str) -> socket.socket:
    """A non-blocking UDP socket bound to ``addr`` (``what``: the option that named it, for a host that does
    not resolve); an EnvironmentFailure in one line when the address cannot be bound."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(resolve(addr, what))
    except OSError as exc:
        sock.close()
        raise EnvironmentFailure(f"cannot bind {addr[0]}:{addr[1]}: {exc.strerror}") from None
    sock.setblocking(False)
    return sock


class UdpEndpoint:
    """Bound to ``bind``, sending to ``peer``; counts sent, send errors and received datagrams."""

    def __init__(self, bind: tuple[str, int], peer: tuple[str, int]) -> None:
        self.peer = resolve(peer, "--peer")
        self.sock = bind_udp(bind, "--bind")
        self.receive_buffer = enlarge_receive_buffer(self.sock)
        self.sent = 0
        self.send_errors = 0
        self.received = 0

    def receive_all(self, limit: int = 256) -> list[bytes]:
        """Every datagram queued now (at most ``limit``, so a flood cannot stall a cycle)."""
        out = []
        recv = self.sock.recv
        for _ in range(limit):
            try:
                out.append(recv(MAX_DATAGRAM))
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # an ICMP error from an earlier send, reported here: not data
                continue
        self.received += len(out)
        return out

    def send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.peer)
            self.sent += 1
        except OSError:
            self.send_errors += 1

    def close(self) -> None:
        self.sock.close()
