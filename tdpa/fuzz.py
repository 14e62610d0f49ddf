"""Hostile traffic against a live ``tdpa run``: random and mutated datagrams at every port.

An on-path attacker without the key: it captures genuine packets on the loopback device (AF_PACKET,
which needs CAP_NET_RAW) and sends, to the robot's, the cloud's and the shim's ports, datagrams made
from them or from nothing (:data:`CATEGORIES`). Each category has exactly one reason under which the
receiving node must drop it, so the nodes' counters can be checked against what was sent, one by one.

:class:`HostileFactory` makes the datagrams (bytes in, bytes out); :func:`fuzz_run` runs the attack
against a ``tdpa run`` subprocess and compares it with a clean run of the same settings.
"""

from __future__ import annotations

import ctypes
import json
import signal
import socket
import struct
import subprocess
import sys
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.wire.codec import MAX_DOF, max_payload
from common.wire.envelope import FLAG_ENCRYPT, FLAG_MAC, HEADER_BYTES, MAX_UDP_PAYLOAD, TAG_BYTES, VERSION
from common.errors import EnvironmentFailure
from common.wire.udp_endpoint import SO_TIMESTAMPNS, STAMP_SPACE, kernel_stamp_ns

# category -> the reason the receiving node gives (common.wire.receiver.REASONS)
CATEGORIES: dict[str, str] = {
    "garbage": "bad_version",  # random bytes
    "oversize": "oversize",  # random bytes beyond any packet's size, up to the UDP maximum
    "wrong_version": "bad_version",  # a genuine packet with another version byte
    "truncated": "truncated",  # a genuine packet cut short
    "bitflip": "forged",  # a genuine packet with 1-8 bits flipped after the fixed prefix
    "forged": "forged",  # a well-formed header, then random sessions, seq, body and tag
    "downgrade": "unauthenticated",  # a genuine packet stripped of its MAC, flagged insecure
    "replay": "replayed",  # a genuine packet sent again
    "reflected": "wrong_role",  # a genuine packet of the other direction
}
SO_ATTACH_FILTER = 26  # linux/filter.h; not in the socket module
REPLAY_AGE_S = 0.1  # replay captures this old: their originals are queued at their first hop
REPLAY_MAX_AGE_S = 1.0  # and no older: far inside the receivers' replay window (4096 packets, 4 s)
CONTROL_CATEGORY = "control_garbage"  # random bytes or absurd JSON at the shim's control port


class HostileFactory:
    """Makes hostile datagrams (sans-IO). ``max_datagram``: the longest genuine datagram [bytes]."""

    def __init__(self, rng: np.random.Generator, max_datagram: int) -> None:
        self.rng = rng
        self.max_datagram = max_datagram
        self._noise = rng.bytes(MAX_UDP_PAYLOAD)

    def _random(self, n: int) -> bytes:
        start = int(self.rng.integers(0, MAX_UDP_PAYLOAD - n + 1))
        return self._noise[start:start + n]

    def make(self, category: str, genuine: bytes | None, other: bytes | None) -> tuple[bytes, str]:
        """A datagram of ``category`` and the category it really is (``garbage`` where the capture it
        needs is missing). genuine: a recent packet to the target; other: one of the other direction."""
        rng = self.rng
        if category in ("wrong_version", "truncated", "bitflip", "forged", "downgrade", "replay") and not genuine:
            category = "garbage"
        if category == "reflected" and not other:
            category = "garbage"
        if category == "garbage":
            data = bytearray(self._random(int(rng.integers(1, self.max_datagram + 1))))
            if data[0] == VERSION:
                data[0] ^= 0xFF
            return bytes(data), category
        if category == "oversize":
            return self._random(int(rng.integers(self.max_datagram + 1, MAX_UDP_PAYLOAD + 1))), category
        if category == "replay":
            return genuine, category
        if category == "reflected":
            return other, category
        data = bytearray(genuine)
        if category == "wrong_version":
            data[0] = (VERSION + int(rng.integers(1, 256))) % 256
        elif category == "truncated":
            del data[int(rng.integers(1, len(data))):]
        elif category == "bitflip":  # distinct bits: two flips of one bit would give back the genuine packet
            for bit in rng.choice((len(data) - 4) * 8, size=int(rng.integers(1, 9)), replace=False):
                data[4 + bit // 8] ^= 1 << (bit % 8)
        elif category == "forged":
            data[4:] = self._random(len(data) - 4)
        elif category == "downgrade":
            secured = data[1] & FLAG_MAC
            data[1] &= ~(FLAG_MAC | FLAG_ENCRYPT) & 0xFF
            if secured:
                del data[-TAG_BYTES:]
        return bytes(data), category

    def control_garbage(self) -> bytes:
        """Not a valid request to the shim's control port: random bytes, wrong JSON, or deep nesting."""
        kind = int(self.rng.integers(0, 4))
        if kind == 0:
            return self._random(int(self.rng.integers(1, 2000)))
        if kind == 1:
            return json.dumps({"up": 5, "sideways": "delay 1ms"}).encode()
        if kind == 2:
            return json.dumps({"down": "delay -3ms"}).encode()
        return b"[" * 50_000


def _udp_source_filter(ports: list[int]) -> bytes:
    """A classic BPF program for an AF_PACKET socket on ``lo``: accept IPv4 UDP frames whose source
    port is one of ``ports``, so that the kernel copies nothing else to us (not our own flood)."""
    ld_h, ld_b, ldx_msh, ld_h_ind, jeq, ret = 0x28, 0x30, 0xB1, 0x48, 0x15, 0x06
    n = len(ports)
    prog = [(ld_h, 0, 0, 12), (jeq, 0, n + 4, 0x0800),  # ethertype IPv4, else drop
            (ld_b, 0, 0, 23), (jeq, 0, n + 2, 17),  # protocol UDP, else drop
            (ldx_msh, 0, 0, 14),  # X = IP header length
            (ld_h_ind, 0, 0, 14)]  # A = UDP source port
    prog += [(jeq, n - i, 0, p) for i, p in enumerate(ports)]  # a match jumps to accept
    prog += [(ret, 0, 0, 0), (ret, 0, 0, 0x40000)]  # drop, accept
    return b"".join(struct.pack("HBBI", *ins) for ins in prog)


class LoopbackSniffer:
    """Captures the UDP datagrams that the nodes themselves send from ``sources`` (their ports) on
    ``lo``: genuine first-hop packets, never one of ours forwarded by the shim. Keeps the last
    ``keep`` per source port with their capture times; non-blocking."""

    def __init__(self, sources: list[int], keep: int = 2000) -> None:
        try:
            self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(0x0800))
        except (PermissionError, AttributeError, OSError) as exc:
            raise EnvironmentFailure(f"capturing genuine packets needs AF_PACKET and CAP_NET_RAW (root): "
                                     f"{exc}") from None
        code = _udp_source_filter(sources)
        self._filter = ctypes.create_string_buffer(code)  # must outlive the setsockopt
        fprog = struct.pack("HL", len(code) // 8, ctypes.addressof(self._filter))
        self.sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, fprog)
        self.sock.bind(("lo", 0))
        self.sock.setblocking(False)
        # capture times from the kernel's stamps (CLOCK_REALTIME, here on the monotonic clock): a
        # sniffer that fell behind must not take an old frame for a young one
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self._realtime_offset_s = time.time() - time.monotonic()
        self.recent: dict[int, deque[tuple[float, bytes]]] = {p: deque(maxlen=keep) for p in sources}

    def drain(self, limit: int = 2000) -> None:
        for _ in range(limit):
            try:
                frame, anc, _, addr = self.sock.recvmsg(70_000, STAMP_SPACE)
            except (BlockingIOError, InterruptedError):
                return
            if addr[2] == socket.PACKET_OUTGOING:  # lo shows each frame twice: keep the incoming copy
                continue
            ip = frame[14:]
            if len(ip) < 28 or ip[9] != 17:  # UDP only (the filter already made sure)
                continue
            ihl = (ip[0] & 0x0F) * 4
            sport = int.from_bytes(ip[ihl:ihl + 2], "big")
            payload = ip[ihl + 8:]
            box = self.recent.get(sport)
            if box is not None and len(payload) >= HEADER_BYTES:
                box.append((self._captured_s(anc), payload))

    def _captured_s(self, anc: list) -> float:
        """A frame's capture time [s, monotonic clock]: the kernel's stamp, or now without one."""
        stamp = kernel_stamp_ns(anc)
        return time.monotonic() if stamp is None else stamp * 1e-9 - self._realtime_offset_s

    def latest(self, port: int) -> bytes | None:
        box = self.recent.get(port)
        return box[-1][1] if box else None

    def delivered(self, port: int, min_age_s: float = REPLAY_AGE_S) -> bytes | None:
        """The newest capture from ``port`` at least ``min_age_s`` old: the kernel has surely queued its
        original at the receiving socket by then, so a copy sent to that socket now lands behind it.
        None if that capture is older than ``REPLAY_MAX_AGE_S`` (the replay then falls back to garbage)."""
        now = time.monotonic()
        for t, data in reversed(self.recent.get(port, ())):
            if now - t >= min_age_s:
                return data if now - t < REPLAY_MAX_AGE_S else None
        return None

    def close(self) -> None:
        self.sock.close()


@dataclass
class Tally:
    """What the attack sent: per target port and category, and what each node must count per reason."""

    sent: Counter = field(default_factory=Counter)  # (target, category) -> datagrams
    expected: dict[str, Counter] = field(default_factory=lambda: {"robot": Counter(), "cloud": Counter(),
                                                                  "netem": Counter()})

    @property
    def total(self) -> int:
        return sum(self.sent.values())


BACKLOG_BYTES = 1 << 20  # the most the target sockets may hold unread (their buffers: 4 MB)
BURST = 200  # datagrams sent between two looks at the sockets and the captures


def socket_queues(ports: list[int]) -> tuple[int, int]:
    """What the UDP sockets bound to 127.0.0.1 at ``ports`` hold unread [bytes, as the kernel books
    them], and how many datagrams the kernel dropped at them (a full buffer), from /proc/net/udp."""
    wanted = {f"0100007F:{p:04X}" for p in ports}
    queued = drops = 0
    with open("/proc/net/udp", encoding="ascii") as f:
        next(f)
        for line in f:
            cols = line.split()
            if cols[1] in wanted:
                queued += int(cols[4].split(":")[1], 16)
                drops += int(cols[-1])
    return queued, drops


def attack(base: int, *, packets: int, seconds: float, seed: int = 0, shim: bool = True) -> Tally:
    """Send ``packets`` hostile datagrams over at least ``seconds`` to the ports of a ``tdpa run`` at
    ``base``. Back-pressure: while the target sockets hold more than :data:`BACKLOG_BYTES` unread
    (a node or the machine stalled), it waits, so no datagram is lost at a full buffer."""
    rng = np.random.default_rng(seed)
    factory = HostileFactory(rng, HEADER_BYTES + max_payload(MAX_DOF) + TAG_BYTES)  # what the nodes admit
    # target port -> (the node that counts it, the sender of the genuine packets that go there, the
    # sender of those of the other direction): the robot sends states from base, the cloud commands
    # from base + 1
    robot_port, cloud_port = base, base + 1
    targets = {robot_port: ("robot", cloud_port, robot_port), cloud_port: ("cloud", robot_port, cloud_port)}
    # a replay goes where its original went, behind it in the same socket (the shim's, with a shim),
    # so that it arrives after it whatever the load: a copy that overtook its original would be applied
    first_hop = {robot_port: robot_port, cloud_port: cloud_port}
    if shim:
        targets[base + 2] = ("cloud", robot_port, cloud_port)  # the shim forwards to the cloud
        targets[base + 3] = ("robot", cloud_port, robot_port)
        first_hop = {robot_port: base + 3, cloud_port: base + 2, base + 2: base + 2, base + 3: base + 3}
    sniffer = LoopbackSniffer([robot_port, cloud_port])
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ports = list(targets)
    categories = list(CATEGORIES)
    tally = Tally()
    t0 = time.monotonic()
    try:
        while tally.total < packets:
            sniffer.drain()
            if socket_queues(ports)[0] > BACKLOG_BYTES:
                time.sleep(0.002)
                continue
            # on schedule, but in bursts of at most BURST, so the sniffer and the back-pressure keep up
            due = min(packets, int(packets * (time.monotonic() - t0) / seconds) + 1, tally.total + BURST)
            while tally.total < due:
                if shim and rng.random() < 0.03:
                    sender.sendto(factory.control_garbage(), ("127.0.0.1", base + 4))
                    tally.sent[(base + 4, CONTROL_CATEGORY)] += 1
                    tally.expected["netem"]["control_rejected"] += 1
                    continue
                port = ports[int(rng.integers(len(ports)))]
                node, same, other = targets[port]
                category = categories[int(rng.integers(len(categories)))]
                if category == "replay":
                    port = first_hop[port]
                genuine = sniffer.delivered(same) if category == "replay" else sniffer.latest(same)
                data, category = factory.make(category, genuine, sniffer.latest(other))
                sender.sendto(data, ("127.0.0.1", port))
                tally.sent[(port, category)] += 1
                tally.expected[node][CATEGORIES[category]] += 1
            time.sleep(0.002)
    finally:
        sniffer.close()
        sender.close()
    return tally


def _launch(out: Path, base: int, duration: float, netem: str | None) -> subprocess.Popen:
    args = [sys.executable, "-m", "tdpa", "run", "fr3-circle", "--duration", str(duration), "--base-port", str(base),
            "--out", str(out), "--set", "scenario.evaluation_start_s=1.0"] + (["--netem", netem] if netem else [])
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_ready(folder: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not (folder / "ready").exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            if proc.poll() is None:
                proc.kill()  # stuck: its stderr ends only when it does
            _, err = proc.communicate()
            raise EnvironmentFailure(f"tdpa run did not start: {(err or '').strip()[-500:]}")
        time.sleep(0.02)


ATTACK_GRACE_S = 600.0  # the most an attacked run may outlast its duration (a slow attacker, a stalled node)


SETTLED_BYTES = 16 << 10  # what the genuine 1 kHz traffic leaves unread at any instant, at most


def _wait_read(ports: list[int], settle_s: float = 0.3, timeout_s: float = 60.0) -> None:
    """Until the sockets at ``ports`` hold no more than the genuine traffic does (the nodes and the
    shim read the attack's datagrams), then ``settle_s`` more for the last of them (the shim's delay,
    one cycle of each node)."""
    deadline = time.monotonic() + timeout_s
    while socket_queues(ports)[0] > SETTLED_BYTES:
        if time.monotonic() > deadline:
            raise EnvironmentFailure(f"the sockets at {ports} were never read down to {SETTLED_BYTES} bytes")
        time.sleep(0.005)
    time.sleep(settle_s)


def _read(out: Path) -> dict[str, dict]:
    return {n: json.loads((out / n / "summary.json").read_text()) for n in ("", "robot", "cloud", "netem")
            if (out / n / "summary.json").is_file()}


def fuzz_run(out: Path, *, base: int, duration: float, packets: int, netem: str = "delay 5ms",
             seed: int = 0, clean: bool = True) -> dict[str, Any]:
    """A clean ``tdpa run`` (unless ``clean`` is false) and one under attack, with the same settings;
    the figures of both, the attack's tally and, per node and reason, what was expected against what
    was counted."""
    runs: dict[str, Any] = {}
    tally = Tally()
    kernel_drops = 0
    for i, label in enumerate(("clean", "attacked")):
        if label == "clean" and not clean:
            continue
        folder = out / label
        port = base + 10 * i
        attacked = label == "attacked"
        # the attacked run ends when every datagram was read, at the earliest after ``duration``: it
        # is given time enough, and stopped with SIGTERM
        proc = _launch(folder, port, duration + (ATTACK_GRACE_S if attacked else 0.0), netem)
        started = time.monotonic()
        try:
            _wait_ready(folder / "robot", proc)
            time.sleep(1.0)  # the session is up
            if attacked:
                sockets = list(range(port, port + 5))  # the nodes', the shim's and its control socket
                drops0 = socket_queues(sockets)[1]
                tally = attack(port, packets=packets, seconds=max(1.0, duration - 4.0), seed=seed, shim=bool(netem))
                _wait_read(sockets)
                kernel_drops = socket_queues(sockets)[1] - drops0
                time.sleep(max(0.0, started + duration - time.monotonic()))
                proc.send_signal(signal.SIGTERM)
        finally:
            _, err = proc.communicate(timeout=duration + ATTACK_GRACE_S + 120)
        if proc.returncode != 0:
            raise EnvironmentFailure(f"tdpa run failed ({proc.returncode}): {err.strip()[-500:]}")
        runs[label] = _read(folder)
    counted = {"robot": runs["attacked"]["robot"]["packets"], "cloud": runs["attacked"]["cloud"]["packets"],
               "netem": runs["attacked"].get("netem", {})}
    check = {node: {reason: {"expected": n, "counted": counted[node].get(reason)} for reason, n in exp.items()}
             for node, exp in tally.expected.items() if exp}
    by_category: Counter = Counter()
    for (_, category), n in tally.sent.items():
        by_category[category] += n
    return {"duration_s": duration, "netem": netem, "sent": tally.total, "sent_by_category": dict(by_category),
            "check": check, "runs": runs, "kernel_drops": kernel_drops,
            "all_counted": all(v["expected"] == v["counted"] for node in check.values() for v in node.values())}
