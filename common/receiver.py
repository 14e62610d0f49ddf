"""The receive path shared by both nodes: decode, validate, keep the newest packet, count the rest.

Loss is hold-last; a packet older than the newest seen (by seq) is stale and not applied; the same
seq again is a duplicate. Nothing here raises on bad input: it is counted under ``malformed``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from common.codec import Decoder, Packet
from common.errors import RemoteError


@dataclass
class RxCounters:
    received: int = 0  # datagrams handed in
    fresh: int = 0  # newest-so-far packets of the expected kind
    stale: int = 0  # older than the newest seen
    duplicate: int = 0  # same seq as the newest seen
    malformed: int = 0  # undecodable, wrong version, kind, size or non-finite


class Receiver:
    """Accepts packets of type ``expect`` for ``n_dof`` joints.

    ``take(inbox)`` returns the newest fresh packet among the datagrams, or None.
    ``last_error`` keeps the reason of the most recent malformed datagram, for diagnostics.
    """

    def __init__(self, n_dof: int, expect: type) -> None:
        self.decoder = Decoder(n_dof)
        self.expect = expect
        self.newest_seq = -1
        self.first_seq = -1  # the first fresh seq: a peer that started earlier lost nothing before it
        self.counters = RxCounters()
        self.last_error = ""

    def take(self, inbox: Iterable[bytes]) -> Packet | None:
        best = None
        c = self.counters
        for data in inbox:
            c.received += 1
            try:
                pkt = self.decoder.decode(data)
            except RemoteError as exc:
                c.malformed += 1
                self.last_error = str(exc)
                continue
            if type(pkt) is not self.expect:
                c.malformed += 1
                self.last_error = f"expected {self.expect.__name__}, got {type(pkt).__name__}"
                continue
            if pkt.seq > self.newest_seq:
                if self.first_seq < 0:
                    self.first_seq = pkt.seq
                self.newest_seq = pkt.seq
                c.fresh += 1
                best = pkt
            elif pkt.seq == self.newest_seq:
                c.duplicate += 1
            else:
                c.stale += 1
        return best

    @property
    def lost_estimate(self) -> int:
        """Sequence numbers between the first and the newest seen that never arrived."""
        if self.first_seq < 0:
            return 0
        return max(0, self.newest_seq - self.first_seq + 1 - self.counters.fresh - self.counters.stale)
