"""The authenticated frame around every packet: who sent it, for which session, and a keyed MAC.

Wire format (little-endian), in front of the codec's msgpack payload::

    version u8 (0xA2) | flags u8 | body length u16 | sender session u64 | peer session u64 | seq u64 |
    configuration digest (18 bytes, common/wire/shared_config.py)
    body (payload, or ChaCha20-Poly1305 ciphertext with its 16-byte tag) | MAC tag (16 bytes, mac mode)

flags: bits 0-1 the sender's role (:class:`Role`: 1 robot, 2 cloud, 3 operator), bit 2
MAC, bit 3 encrypted. The digest names what the two nodes must share (scheme, joints, period, model,
the scheme's parameters); a receiver refuses a peer whose digest is not its own. A session id is a
random u64 drawn by each node process at start; the peer session is the id of the peer incarnation
the sender is talking to (0: none yet). The whole header is authenticated.

Keys: every sender session gets its own key, ``BLAKE2b(key=K, "tdpa-cloud/v1" | role | session)``, so
that a restarted node (seq from 0 again) never reuses a nonce, and a MAC from one session never
verifies in another. MAC: keyed BLAKE2b-128 over header and body.

``Envelope.open`` never raises: it returns the frame or the reason it was dropped.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal, NamedTuple

from common.errors import EnvironmentFailure, LocalError
from common.wire.shared_config import DIGEST_BYTES

VERSION = 0xA2  # 0xA1 had no configuration digest


class Role(IntEnum):
    """Who sent a frame (the flags' bits 0-1)."""

    ROBOT = 1
    CLOUD = 2
    OPERATOR = 3  # the tele-operation topology's master station, in the cloud's place


ROLE_ROBOT, ROLE_CLOUD, ROLE_OPERATOR = Role.ROBOT, Role.CLOUD, Role.OPERATOR
ROLE_NAMES = {role: role.name.lower() for role in Role}
FLAG_MAC, FLAG_ENCRYPT = 0x04, 0x08
_MODE_FLAGS = {"insecure": 0, "mac": FLAG_MAC, "encrypt": FLAG_ENCRYPT}
_HEADER = struct.Struct(f"<BBHQQQ{DIGEST_BYTES}s")
HEADER_BYTES = _HEADER.size  # 46
TAG_BYTES = 16
MAX_UDP_PAYLOAD = 65507
Mode = Literal["insecure", "mac", "encrypt"]
MODES: tuple[str, ...] = tuple(_MODE_FLAGS)


@dataclass(frozen=True)
class Security:
    """``mode``: insecure (no MAC), mac (authenticated, default) or encrypt (ChaCha20-Poly1305);
    ``key``: the 32-byte pre-shared key (not for insecure)."""

    mode: Mode = "mac"
    key: bytes | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.mode not in _MODE_FLAGS:
            raise LocalError(f"security mode '{self.mode}' is not one of {', '.join(MODES)}")
        if self.mode != "insecure" and (self.key is None or len(self.key) != 32):
            raise LocalError(f"security mode '{self.mode}' needs a 32-byte key (tdpa keygen FILE, --key-file FILE)")
        if self.mode == "encrypt":
            _aead_class()  # fail at start-up, not at the first packet


def new_session_id() -> int:
    """A random, non-zero u64 for this process's session."""
    return secrets.randbits(64) or 1


def lockstep_security(seed: int) -> Security:
    """MAC mode with a key fixed by ``seed``: the simulation runs the real framing, deterministically."""
    return Security("mac", hashlib.blake2b(f"tdpa lockstep {seed}".encode(), digest_size=32).digest())


class Frame(NamedTuple):
    """An authenticated frame: the sender's and its peer's session ids, seq, the codec payload, and the
    sender's configuration digest."""

    sender: int
    peer: int
    seq: int
    payload: bytes
    config: bytes


def _aead_class():
    try:
        from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305
    except ImportError:
        raise EnvironmentFailure("--encrypt needs the 'cryptography' package: "
                                 "pip install 'tdpa-cloud[encrypt]'") from None
    return ChaCha20Poly1305


class Envelope:
    """Seals this node's packets and opens the peer's.

    role: this node's role (a :class:`Role`); peer_role: the role it talks to (default: a robot talks to
    a cloud, any other role to a robot); session: this process's session id (u64, != 0);
    max_payload: the longest codec payload the peer can legitimately send [bytes]; longer frames are
    dropped as oversize before any other work. config: this node's configuration digest
    (:meth:`common.wire.shared_config.SharedConfig.digest`), sent in every frame.
    """

    def __init__(self, role: int, security: Security, session: int, *, max_payload: int, config: bytes,
                 peer_role: int | None = None) -> None:
        if role not in ROLE_NAMES or (peer_role is not None and (peer_role not in ROLE_NAMES or peer_role == role)):
            raise LocalError(f"role and peer_role must be two of {sorted(ROLE_NAMES)}, got {role} and {peer_role}")
        if not 0 < session < 1 << 64:
            raise LocalError(f"session id must be a non-zero u64, got {session}")
        if len(config) != DIGEST_BYTES:
            raise LocalError(f"a configuration digest has {DIGEST_BYTES} bytes, got {len(config)}")
        self.role = role
        self.peer_role = peer_role or (ROLE_CLOUD if role == ROLE_ROBOT else ROLE_ROBOT)
        self.config = config
        self.security = security
        self.session = session
        self._mode_flags = _MODE_FLAGS[security.mode]
        self._flags = role | self._mode_flags
        extra = TAG_BYTES if security.mode != "insecure" else 0
        self.max_datagram = HEADER_BYTES + max_payload + extra
        self._tag_bytes = TAG_BYTES if security.mode == "mac" else 0
        self._own = self._keyed(self._session_key(role, session))
        self._peers: dict[int, object] = {}  # verified peer sessions -> their keyed MAC state or AEAD

    def _session_key(self, role: int, session: int) -> bytes:
        if self.security.key is None:
            return b""
        return hashlib.blake2b(b"tdpa-cloud/v1" + bytes([role]) + session.to_bytes(8, "little"),
                               key=self.security.key, digest_size=32).digest()

    def _keyed(self, key: bytes):
        """What seals or opens with a session's ``key``: a keyed BLAKE2b state to copy per frame (the key
        block is compressed once, not per frame), the AEAD, or None when insecure."""
        mode = self.security.mode
        if mode == "mac":
            return hashlib.blake2b(key=key, digest_size=TAG_BYTES)
        return _aead_class()(key) if mode == "encrypt" else None

    def seal(self, payload: bytes, *, seq: int, peer: int) -> bytes:
        """The datagram for ``payload`` with sequence number ``seq``, addressed to peer session ``peer``."""
        mode = self.security.mode
        body_len = len(payload) + (TAG_BYTES if mode == "encrypt" else 0)
        header = _HEADER.pack(VERSION, self._flags, body_len, self.session, peer, seq, self.config)
        if mode == "mac":
            mac = self._own.copy()
            mac.update(header)
            mac.update(payload)
            return header + payload + mac.digest()
        if mode == "encrypt":
            return header + self._own.encrypt(_nonce(seq), payload, header)
        return header + payload

    def open(self, data: bytes) -> Frame | str:
        """The frame in ``data``, or the reason it is dropped (see :data:`common.wire.receiver.REASONS`)."""
        n = len(data)
        if n > self.max_datagram:
            return "oversize"
        if n and data[0] != VERSION:
            return "bad_version"
        if n < HEADER_BYTES:
            return "truncated"
        _, flags, body_len, sender, peer, seq, config = _HEADER.unpack_from(data)
        if flags & 0xF0:
            return "malformed"
        mode_flags = flags & (FLAG_MAC | FLAG_ENCRYPT)
        if mode_flags != self._mode_flags:
            return "unauthenticated" if mode_flags == 0 else "mode_mismatch"
        if n != HEADER_BYTES + body_len + self._tag_bytes:
            return "truncated"
        if flags & 0x03 != self.peer_role:
            return "wrong_role"
        mode = self.security.mode
        if mode == "insecure":
            return Frame(sender, peer, seq, data[HEADER_BYTES:], config)
        keyed = self._peers.get(sender)
        fresh = keyed is None
        if fresh:
            keyed = self._keyed(self._session_key(self.peer_role, sender))
        if mode == "mac":
            end = n - TAG_BYTES
            mac = keyed.copy()
            mac.update(data[:end])
            if not hmac.compare_digest(mac.digest(), data[end:]):
                return "forged"
            payload = data[HEADER_BYTES:end]
        else:
            try:
                payload = keyed.decrypt(_nonce(seq), data[HEADER_BYTES:], data[:HEADER_BYTES])
            except Exception:  # cryptography's InvalidTag: altered, forged or another key
                return "forged"
        if fresh:
            if len(self._peers) >= 16:  # a few restarts' worth; authenticated sessions only
                self._peers.clear()
            self._peers[sender] = keyed
        return Frame(sender, peer, seq, payload, config)


def _nonce(seq: int) -> bytes:
    return b"\0\0\0\0" + seq.to_bytes(8, "little")
