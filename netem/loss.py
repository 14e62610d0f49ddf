"""Random (Bernoulli) packet loss."""

from __future__ import annotations

import random

from common.errors import LocalError


class RandomLoss:
    """Drops each packet independently with probability ``loss_pct`` [%]."""

    def __init__(self, loss_pct: float) -> None:
        if not 0.0 <= loss_pct <= 100.0:
            raise LocalError(f"loss_pct must lie in [0, 100], got {loss_pct}")
        self.p = loss_pct / 100.0

    def drop(self, rng: random.Random) -> bool:
        return self.p > 0.0 and rng.random() < self.p
