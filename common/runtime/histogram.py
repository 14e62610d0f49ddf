"""A fixed-size histogram of non-negative integers (e.g. microseconds), after the HdrHistogram design.

Values below ``2**sub_bits`` have buckets of width 1; above, each power of two is split into
``2**(sub_bits - 1)`` buckets, so a bucket's width is at most ``2**-(sub_bits - 1)`` of its values
(0.1 % for the default 11 bits). Memory is fixed by the largest value, whatever the number of values:
11 bits up to 2**40 (12.7 days in µs) take 31 k counters, 250 kB. Recording is a few integer
operations, cheap enough for every cycle of a 1 kHz loop; percentiles cover every value recorded.
"""

from __future__ import annotations

import numpy as np

from common.errors import LocalError


class Histogram:
    """Counts of values in [0, 2**max_bits); a larger value counts in the top bucket (``clipped``)."""

    def __init__(self, *, sub_bits: int = 11, max_bits: int = 40) -> None:
        if not 1 <= sub_bits < max_bits <= 62:
            raise LocalError(f"need 1 <= sub_bits < max_bits <= 62, got sub_bits={sub_bits}, max_bits={max_bits}")
        self.sub_bits = sub_bits
        self.half = 1 << (sub_bits - 1)
        self.top = (1 << max_bits) - 1
        self.counts = np.zeros(self._index(self.top) + 1, dtype=np.int64)
        self.total = 0
        self.clipped = 0  # values above the top, counted at the top
        self.max = 0
        self.sum = 0

    def _index(self, v: int) -> int:
        shift = v.bit_length() - self.sub_bits
        return v if shift <= 0 else shift * self.half + (v >> shift)

    def _lower(self, index: np.ndarray) -> np.ndarray:
        """The smallest value of each bucket."""
        shift = np.maximum(index // self.half - 1, 0)
        return np.where(index < 2 * self.half, index, (index - shift * self.half) << shift)

    def record(self, value: int) -> None:
        """Count one value (negative values count as 0)."""
        v = max(int(value), 0)
        if v > self.top:
            self.clipped += 1
            v = self.top
        self.counts[self._index(v)] += 1
        self.total += 1
        self.sum += v
        if v > self.max:
            self.max = v

    def percentile(self, q: float) -> float:
        """The value at percentile ``q`` in [0, 100]: the middle of its bucket (exact below 2**sub_bits), 0 if empty."""
        if not self.total:
            return 0.0
        rank = max(1, int(np.ceil(q / 100.0 * self.total)))
        index = int(np.searchsorted(np.cumsum(self.counts), rank))
        lower = int(self._lower(np.array([index]))[0])
        width = int(self._lower(np.array([index + 1]))[0]) - lower
        return float(min(lower + (width - 1) / 2.0, self.max))

    def mean(self) -> float:
        return self.sum / self.total if self.total else 0.0
