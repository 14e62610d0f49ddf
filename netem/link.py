"""A link: one direction of the network, composing loss and delay under one seeded generator."""

from __future__ import annotations

import random
from typing import Protocol

from netem.delay import Delay
from netem.loss import RandomLoss


class LinkModel(Protocol):
    """What a channel asks of a model: the release times [ns] of a packet sent at ``now_ns``.

    An empty list drops the packet; two or more entries duplicate it.
    """

    def transmit(self, now_ns: int, size: int) -> list[int]: ...


class Link:
    """Loss, then delay with jitter, seeded by ``seed`` (any int or str) for reproducible runs."""

    def __init__(self, delay: Delay, loss: RandomLoss, seed: int | str = 0) -> None:
        self.delay = delay
        self.loss = loss
        self.rng = random.Random(seed)

    @classmethod
    def from_config(cls, cfg, seed: int | str) -> "Link":
        """From a :class:`common.config.LinkSection`."""
        return cls(Delay(cfg.delay_ms, cfg.jitter_ms, cfg.distribution), RandomLoss(cfg.loss_pct), seed)

    def transmit(self, now_ns: int, size: int) -> list[int]:
        rng = self.rng
        if self.loss.drop(rng):
            return []
        return [now_ns + self.delay.sample_ns(rng)]
