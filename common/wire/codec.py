"""Packet codec: state (robot -> cloud) and command (cloud -> robot) packets, and the tele-operation
topology's operator (operator -> slave robot) and slave (slave -> operator) packets, msgpack-encoded.

Wire format: a msgpack array ``[version, kind, seq, t_ns, echo_seq, echo_t_ns, e_in, *ints, *vectors]``;
only the tele-operation kinds have ints (their mode fields, common/control/mode.py).
Vectors travel as little-endian float64 bytes, so a peer in any language reads them without a
schema. In the wave scheme (docs/WAVE.md) the state's ``dq`` carries the wave ``u`` and the command's
``tau`` the wave ``v``; ``e_in`` is then the sender's cumulative sent wave energy. ``decode`` either returns a packet or raises :class:`RemoteError`, never anything else.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import msgpack
import numpy as np

from common.errors import LocalError, RemoteError

PROTOCOL_VERSION = 1
KIND_STATE = 1
KIND_COMMAND = 2
KIND_OPERATOR = 3
KIND_SLAVE = 4
_F64 = np.dtype("<f8")
_HEADER = 7  # version, kind, seq, t_ns, echo_seq, echo_t_ns, e_in
# kind -> (ints after the header, vectors)
_LAYOUT = {KIND_STATE: (0, 2), KIND_COMMAND: (0, 1), KIND_OPERATOR: (2, 2), KIND_SLAVE: (3, 2)}
_FIELDS = {kind: _HEADER + ints + vectors for kind, (ints, vectors) in _LAYOUT.items()}  # kind -> array length
REPLAY_STATES: tuple[str, ...] = ("idle", "approach", "replay", "done")  # SlavePacket.replay's codes


class StatePacket(NamedTuple):
    """Robot -> cloud.

    seq: sender's sequence number, starts at 0. t_ns: sender clock [ns].
    echo_seq / echo_t_ns: the newest command seq seen and its sender time (-1 if none), for RTT.
    e_in: robot port's cumulative input energy E1_in [J].
    dq: robot joint velocity [rad/s], shape (n,). q: robot joint position [rad], shape (n,).
    """

    seq: int
    t_ns: int
    echo_seq: int
    echo_t_ns: int
    e_in: float
    dq: np.ndarray
    q: np.ndarray


class CommandPacket(NamedTuple):
    """Cloud -> robot.

    seq, t_ns, echo_seq, echo_t_ns: as in :class:`StatePacket` (echo of the newest state).
    e_in: cloud port's cumulative input energy E2_in [J].
    tau: commanded joint torque without gravity [N·m], shape (n,).
    """

    seq: int
    t_ns: int
    echo_seq: int
    echo_t_ns: int
    e_in: float
    tau: np.ndarray


class OperatorPacket(NamedTuple):
    """Operator -> slave robot (tele-operation).

    seq, t_ns, echo_seq, echo_t_ns: as in :class:`StatePacket` (echo of the newest slave packet).
    e_in: the master port's cumulative sent wave energy [J].
    mode_req: the requested mode, 0 teleop, 1 autonomous; epoch: its request's number (>= 0, monotone).
    u: the master's wave [sqrt(W)], shape (n,) (the raw-positions ablation: dq_m [rad/s]).
    q_m: the master's joints [rad], shape (n,), for the position channel.
    """

    seq: int
    t_ns: int
    echo_seq: int
    echo_t_ns: int
    e_in: float
    mode_req: int
    epoch: int
    u: np.ndarray
    q_m: np.ndarray


class SlavePacket(NamedTuple):
    """Slave robot -> operator (tele-operation).

    seq, t_ns, echo_seq, echo_t_ns, e_in: as in :class:`OperatorPacket`, of the slave's port.
    mode_active: the slave's mode (0 teleop, 1 autonomous); ack_epoch: the operator epoch it belongs to.
    replay: the replay's state, an index into :data:`REPLAY_STATES`.
    v: the slave's wave [sqrt(W)], shape (n,) (the raw-positions ablation: dq_s [rad/s]).
    q_s: the slave's joints [rad], shape (n,).
    """

    seq: int
    t_ns: int
    echo_seq: int
    echo_t_ns: int
    e_in: float
    mode_active: int
    ack_epoch: int
    replay: int
    v: np.ndarray
    q_s: np.ndarray


Packet = StatePacket | CommandPacket | OperatorPacket | SlavePacket


def _vec(a: np.ndarray) -> bytes:
    return (a if a.dtype == _F64 else a.astype(_F64)).tobytes()


_PACK = msgpack.Packer(autoreset=True).pack  # reused: a Packer per call costs more than the packing


def encode(packet: Packet) -> bytes:
    """Encode a packet to bytes (not thread-safe: one shared packer; each node runs one thread)."""
    if type(packet) is StatePacket:
        seq, t_ns, echo_seq, echo_t_ns, e_in, dq, q = packet
        return _PACK([PROTOCOL_VERSION, KIND_STATE, seq, t_ns, echo_seq, echo_t_ns, float(e_in), _vec(dq), _vec(q)])
    if type(packet) is CommandPacket:
        seq, t_ns, echo_seq, echo_t_ns, e_in, tau = packet
        return _PACK([PROTOCOL_VERSION, KIND_COMMAND, seq, t_ns, echo_seq, echo_t_ns, float(e_in), _vec(tau)])
    kind = KIND_OPERATOR if type(packet) is OperatorPacket else KIND_SLAVE
    head, vectors = packet[:5], packet[-2:]
    return _PACK([PROTOCOL_VERSION, kind, *head[:4], float(head[4]), *(int(i) for i in packet[5:-2]),
                  *(_vec(v) for v in vectors)])


MAX_DOF = 32  # the most joints a receiver admits a peer's packet for, before the MAC: a peer set up for
# another robot then authenticates and is refused as config_mismatch, not as oversize


def max_payload(n_dof: int) -> int:
    """The longest payload a packet for ``n_dof`` joints can have [bytes]: a msgpack array header,
    seven header fields and up to three ints of at most 9 bytes each, and two vectors with their bin headers."""
    return 1 + 10 * 9 + 2 * (5 + 8 * n_dof)


class Decoder:
    """Decodes packets for a fixed number of joints ``n_dof`` and validates every field."""

    def __init__(self, n_dof: int) -> None:
        if n_dof < 1:
            raise LocalError(f"n_dof must be >= 1, got {n_dof}")
        self.n_dof = n_dof
        self._vec_bytes = 8 * n_dof

    def decode(self, data: bytes) -> Packet:
        """Return the packet in ``data`` or raise :class:`RemoteError` saying what is wrong."""
        try:
            obj = msgpack.unpackb(data)
        except Exception as exc:  # msgpack raises many types on garbage; all mean the same here
            raise RemoteError(f"undecodable packet: {type(exc).__name__}") from None
        if type(obj) is not list or len(obj) < 2:
            raise RemoteError("packet is not a msgpack array with a header")
        version, kind = obj[0], obj[1]
        if type(version) is not int or version != PROTOCOL_VERSION:
            raise RemoteError(f"protocol version {version!r}, expected {PROTOCOL_VERSION}")
        if type(kind) is not int or kind not in _FIELDS:
            raise RemoteError(f"unknown packet kind {kind!r}")
        if len(obj) != _FIELDS[kind]:
            raise RemoteError(f"packet kind {kind} has {len(obj)} fields, expected {_FIELDS[kind]}")
        seq, t_ns, echo_seq, echo_t_ns, e_in = obj[2:_HEADER]
        if not (type(seq) is int and type(t_ns) is int and type(echo_seq) is int and type(echo_t_ns) is int
                and seq >= 0 and echo_seq >= -1):
            raise RemoteError(f"bad integer header fields: seq={seq!r} t_ns={t_ns!r} "
                              f"echo_seq={echo_seq!r} echo_t_ns={echo_t_ns!r}")
        if type(e_in) is not float or not 0.0 <= e_in < math.inf:  # NaN fails the comparison
            raise RemoteError(f"field e_in is not a finite non-negative float: {e_in!r}")
        ints, n_vectors = _LAYOUT[kind]
        mode = obj[_HEADER:_HEADER + ints]
        if any(type(i) is not int or i < 0 for i in mode) or (ints and mode[0] > 1) or (
                kind == KIND_SLAVE and mode[2] >= len(REPLAY_STATES)):
            raise RemoteError(f"bad mode fields of packet kind {kind}: {mode!r}")
        nb = self._vec_bytes
        vectors = obj[_HEADER + ints:]
        for i, value in enumerate(vectors):
            if type(value) is not bytes or len(value) != nb:
                size = len(value) if isinstance(value, (bytes, str, list)) else type(value).__name__
                raise RemoteError(f"vector {i} must be {nb} bytes ({self.n_dof} float64), got {size}")
        flat = np.frombuffer(b"".join(vectors), dtype=_F64)  # one buffer, one finiteness check
        if not np.isfinite(flat).all():
            raise RemoteError("a vector holds non-finite numbers")
        n = self.n_dof
        if kind == KIND_STATE:
            return StatePacket(seq, t_ns, echo_seq, echo_t_ns, e_in, flat[:n], flat[n:])
        if kind == KIND_COMMAND:
            return CommandPacket(seq, t_ns, echo_seq, echo_t_ns, e_in, flat)
        cls = OperatorPacket if kind == KIND_OPERATOR else SlavePacket
        return cls(seq, t_ns, echo_seq, echo_t_ns, e_in, *mode, flat[:n], flat[n:])
