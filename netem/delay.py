"""Delay with jitter: each packet's one-way delay, drawn from a seeded generator."""

from __future__ import annotations

import random

from common.config import DISTRIBUTIONS
from common.errors import LocalError


class Delay:
    """One-way delay ``delay_ms`` [ms] with jitter ``jitter_ms`` [ms].

    distribution "uniform": delay ± jitter; "normal": sigma = jitter. Never below zero.
    Jitter lets packets overtake each other (reordering), as netem without a pfifo child does.
    """

    def __init__(self, delay_ms: float, jitter_ms: float = 0.0, distribution: str = "uniform") -> None:
        if delay_ms < 0 or jitter_ms < 0:
            raise LocalError(f"delay_ms and jitter_ms must be >= 0, got {delay_ms}, {jitter_ms}")
        if distribution not in DISTRIBUTIONS:
            raise LocalError(f"distribution {distribution!r} is not one of {DISTRIBUTIONS}")
        self.delay_ns = delay_ms * 1e6
        self.jitter_ns = jitter_ms * 1e6
        self.distribution = distribution

    def sample_ns(self, rng: random.Random) -> int:
        """One packet's delay [ns]."""
        if self.jitter_ns == 0.0:
            d = self.delay_ns
        elif self.distribution == "uniform":
            d = self.delay_ns + rng.uniform(-self.jitter_ns, self.jitter_ns)
        else:
            d = rng.gauss(self.delay_ns, self.jitter_ns)
        return max(0, int(round(d)))
