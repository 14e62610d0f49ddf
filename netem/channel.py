"""The virtual channel of the lockstep simulation: encoded bytes in, released bytes out, on virtual time."""

from __future__ import annotations

import heapq
from dataclasses import dataclass

from netem.link import LinkModel


@dataclass
class ChannelCounters:
    sent: int = 0  # packets handed to the channel
    delivered: int = 0  # copies released to the receiver
    lost: int = 0  # packets dropped by the model
    duplicated: int = 0  # extra copies made by the model


class VirtualChannel:
    """Carries bytes through a :class:`LinkModel`; ``receive(now_ns)`` releases what is due, in release order."""

    def __init__(self, model: LinkModel) -> None:
        self.model = model
        self.counters = ChannelCounters()
        self._heap: list[tuple[int, int, bytes]] = []
        self._order = 0  # tie-break: equal release times keep send order

    def send(self, now_ns: int, data: bytes) -> None:
        releases = self.model.transmit(now_ns, data)
        c = self.counters
        c.sent += 1
        if not releases:
            c.lost += 1
        c.duplicated += max(0, len(releases) - 1)
        for t, copy in releases:
            heapq.heappush(self._heap, (t, self._order, copy))
            self._order += 1

    def receive(self, now_ns: int) -> list[bytes]:
        out = []
        heap = self._heap
        while heap and heap[0][0] <= now_ns:
            out.append(heapq.heappop(heap)[2])
        self.counters.delivered += len(out)
        return out

    @property
    def in_flight(self) -> int:
        return len(self._heap)
