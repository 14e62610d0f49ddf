"""The receive path shared by both nodes: open the frame, check the session and the replay window,
decode, keep the newest packet, and count every datagram that is dropped under its reason.

Sessions: each node process draws a random session id at start. The first authenticated frame from a
peer session starts a session with it; a frame from a different, not yet seen peer session means the
peer restarted: the receiver retires the old id (its late frames are dropped as ``other_session``) and
reports the change through ``peer_session`` and ``session_changes``, for the core to reset its energy
accounting. With ``require_ack`` (the robot) only frames addressed to this node's own session count:
a command computed for an earlier robot process is never applied.

Configuration: a frame whose digest (common/wire/shared_config.py) is not ours comes from a peer that runs
another scheme, robot or period; it is dropped as ``config_mismatch`` before it can start a session,
and ``mismatch`` names what differs, once; ``refused`` says the last ``take`` dropped one, so the node
can tell its peer (a misconfigured peer learns of it from our packets' digest in turn).

Loss is hold-last; a packet older than the newest seen (by seq) is stale and not applied. Nothing here
raises on bad input.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields
from typing import Iterable

from common.wire.codec import Decoder, Packet
from common.wire.envelope import ROLE_NAMES, Envelope, Frame
from common.errors import RemoteError
from common.wire.replay_window import ReplayWindow
from common.wire.shared_config import describe

# why a datagram was dropped, in the order the checks run
REASONS: tuple[str, ...] = (
    "oversize",  # longer than any packet of the peer can be
    "bad_version",  # not our protocol version (or not our protocol)
    "truncated",  # shorter than its header says
    "malformed",  # authenticated, but the header flags or the payload do not decode as the expected packet
    "unauthenticated",  # no MAC while we require one
    "mode_mismatch",  # MAC-only vs encrypted vs insecure: the peer is configured differently
    "wrong_role",  # not sent by the peer's role (e.g. our own packets reflected back)
    "forged",  # the MAC or the AEAD tag does not verify: altered, forged, truncated or another key
    "config_mismatch",  # authenticated, but the peer runs another scheme, robot or period (common/wire/shared_config.py)
    "other_session",  # from a retired peer session, or (robot) addressed to another incarnation of us
    "replayed",  # a sequence number already seen in this session: a replay or a network duplicate
    "stale",  # older than the newest packet held (reordered or too old): not applied
)


@dataclass
class RxCounters:
    received: int = 0  # datagrams handed in
    fresh: int = 0  # newest-so-far packets of the expected kind: applied
    oversize: int = 0
    bad_version: int = 0
    truncated: int = 0
    malformed: int = 0
    unauthenticated: int = 0
    mode_mismatch: int = 0
    wrong_role: int = 0
    forged: int = 0
    config_mismatch: int = 0
    other_session: int = 0
    replayed: int = 0
    stale: int = 0

    def dropped(self) -> dict[str, int]:
        """Every reason with its count."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in REASONS}


class Receiver:
    """Accepts packets of type ``expect`` for ``n_dof`` joints through ``envelope``.

    ``take(inbox)`` returns the newest fresh packet among the datagrams, or None; ``acked`` says
    whether that packet's sender was talking to our own session (its energy figure belongs to this
    session). ``last_error`` keeps the reason of the most recent dropped datagram, for diagnostics.
    """

    def __init__(self, n_dof: int, expect: type, envelope: Envelope, *, require_ack: bool = False,
                 window: int = 4096) -> None:
        self.decoder = Decoder(n_dof)
        self.expect = expect
        self.envelope = envelope
        self.require_ack = require_ack
        self.window = ReplayWindow(window)
        self.peer_session = 0  # the peer process we are in session with (0: none yet)
        self.session_changes = 0  # peer sessions started (the first one included)
        self._retired: deque[int] = deque(maxlen=64)
        self.acked = False
        self.counters = RxCounters()
        self._why: tuple[str, tuple] = ("", ())
        self.mismatch = ""  # what differs from the first peer whose configuration did (empty: none)
        self.refused = False  # the last take dropped a frame of a peer configured otherwise
        self._first_seq = -1
        self._session_fresh = self._session_stale = 0
        self._lost_before = 0  # lost in earlier peer sessions

    def take(self, inbox: Iterable[bytes]) -> Packet | None:
        best = None
        c = self.counters
        own = self.envelope.session
        self.refused = False
        for data in inbox:
            c.received += 1
            frame = self.envelope.open(data)
            if type(frame) is not Frame:
                self._drop(frame, frame)
                continue
            if frame.config != self.envelope.config:
                self._drop("config_mismatch", "the peer's configuration differs")
                self.refused = True
                if not self.mismatch:
                    self.mismatch = describe(self.envelope.config, frame.config, ROLE_NAMES[self.envelope.role],
                                             ROLE_NAMES[self.envelope.peer_role])
                continue
            if frame.sender in self._retired or (self.require_ack and frame.peer != own):
                self._drop("other_session", "a frame of another session")
                continue
            if frame.sender != self.peer_session:
                self._new_session(frame.sender)
                best = None  # what came before in this batch belongs to the old session
            verdict = self.window.admit(frame.seq)
            if verdict == "replayed":
                self._drop("replayed", "seq {} seen before", frame.seq)
                continue
            if verdict != "newest":
                self._session_stale += 1
                self._drop("stale", "seq {} older than {}", frame.seq, self.window.newest)
                continue
            try:
                pkt = self.decoder.decode(frame.payload)
            except RemoteError as exc:
                self._drop("malformed", str(exc))
                continue
            if type(pkt) is not self.expect or pkt.seq != frame.seq:
                self._drop("malformed", f"expected a {self.expect.__name__} with seq {frame.seq}, "
                                        f"got a {type(pkt).__name__} with seq {pkt.seq}")
                continue
            if self._first_seq < 0:
                self._first_seq = pkt.seq
            self._session_fresh += 1
            c.fresh += 1
            best = pkt
            self.acked = frame.peer == own
        return best

    def _drop(self, reason: str, why: str, *args: object) -> None:
        """Count a datagram dropped for ``reason``; ``why.format(*args)`` says why, formatted only when read
        (half of a jittered stream's datagrams can arrive stale)."""
        setattr(self.counters, reason, getattr(self.counters, reason) + 1)
        self._why = (why, args)

    @property
    def last_error(self) -> str:
        """Why the most recent datagram was dropped ("" if none was)."""
        why, args = self._why
        return why.format(*args) if args else why

    def _new_session(self, sender: int) -> None:
        if self.peer_session:
            self._retired.append(self.peer_session)
        self._lost_before = self.lost_estimate
        self.peer_session = sender
        self.session_changes += 1
        self.window.reset()
        self._first_seq = -1
        self._session_fresh = self._session_stale = 0
        self.acked = False

    @property
    def lost_estimate(self) -> int:
        """Sequence numbers between the first and the newest seen of each peer session that never arrived."""
        if self._first_seq < 0:
            return self._lost_before
        span = self.window.newest - self._first_seq + 1
        return self._lost_before + max(0, span - self._session_fresh - self._session_stale)
