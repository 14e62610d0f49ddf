"""A sliding replay window over sequence numbers, as IPsec keeps one (RFC 4303 §3.4.3)."""

from __future__ import annotations

from typing import Literal

from common.errors import LocalError

Verdict = Literal["newest", "late", "replayed", "too_old"]


class ReplayWindow:
    """Remembers which of the last ``size`` sequence numbers [packets] below the newest were seen.

    ``admit(seq)`` marks ``seq`` and says what it was: ``newest`` (above every seq so far), ``late``
    (inside the window, not seen before: a reordered packet), ``replayed`` (seen before: a replay or a
    network duplicate) or ``too_old`` (below the window: cannot tell, never newer than what we hold).
    """

    def __init__(self, size: int = 4096) -> None:
        if size < 1:
            raise LocalError(f"size must be >= 1, got {size}")
        self.size = size
        self._full = (1 << size) - 1
        self.reset()

    def reset(self) -> None:
        self.newest = -1
        self._seen = 0  # bit i: newest - i was seen

    def admit(self, seq: int) -> Verdict:
        if seq > self.newest:
            shift = seq - self.newest
            self._seen = ((self._seen << shift) | 1) & self._full if shift < self.size else 1
            self.newest = seq
            return "newest"
        back = self.newest - seq
        if back >= self.size:
            return "too_old"
        bit = 1 << back
        if self._seen & bit:
            return "replayed"
        self._seen |= bit
        return "late"
