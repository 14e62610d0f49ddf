"""What a core keeps of its peer's packets, the same on every node: the newest fresh packet's sequence number
and send time, which the next packet out echoes; the round trip that packet's echo of our own time gives; and
the cycles since it came, which each core's silence rule counts (the robot's and the slave's safe mode, the
cloud's and the operator's lost link)."""

from __future__ import annotations


class PeerLink:
    """echo_seq, echo_t_ns [ns]: the newest fresh packet's seq and send time (-1 before one); rtt_ns [ns]: its
    round trip from its echo of our time (-1 if none); since_fresh [cycles]: cycles since it; fresh_cycles: the
    cycles that brought a fresh packet."""

    def __init__(self) -> None:
        self.echo_seq = -1
        self.echo_t_ns = -1
        self.rtt_ns = -1
        self.since_fresh = 0
        self.fresh_cycles = 0

    def fresh(self, seq: int, t_ns: int, echo_t_ns: int, now_ns: int) -> None:
        """A fresh packet (``seq``, sent at the peer's ``t_ns``, echoing our ``echo_t_ns``) at our clock ``now_ns``."""
        self.since_fresh = 0
        self.fresh_cycles += 1
        self.echo_seq, self.echo_t_ns = seq, t_ns
        self.rtt_ns = now_ns - echo_t_ns if echo_t_ns >= 0 else -1

    def silent(self) -> int:
        """A cycle without a fresh packet: the cycles since the last one, this one counted."""
        self.since_fresh += 1
        return self.since_fresh
