"""Loss models with netem's meanings: random (optionally correlated), Gilbert-Elliott, 4-state Markov.

Each model's ``drop(rng)`` decides one packet. Correlation in ``random`` blends the draw with the
previous one as netem does (which, as in netem, also changes the marginal rate).
"""

from __future__ import annotations

import random

from common.errors import LocalError


def _prob(value_pct: float, name: str) -> float:
    if not 0.0 <= value_pct <= 100.0:
        raise LocalError(f"{name} must lie in [0, 100] %, got {value_pct}")
    return value_pct / 100.0


class Chance:
    """A netem probability ``pct`` [%] with correlation ``corr_pct`` [%]: each draw blends with the last
    one. ``drop(rng)`` (or calling it) says whether this packet is the one hit."""

    def __init__(self, pct: float, corr_pct: float = 0.0, name: str = "probability") -> None:
        self.p = _prob(pct, name)
        self.rho = _prob(corr_pct, f"{name} correlation")
        self._last = 0.0

    def drop(self, rng: random.Random) -> bool:
        if self.p == 0.0:
            return False
        u = rng.random()
        if self.rho:
            u = (1.0 - self.rho) * u + self.rho * self._last
            self._last = u
        return u < self.p

    __call__ = drop


class RandomLoss(Chance):
    """netem ``loss random P [CORR]``: drops with probability ``loss_pct`` [%]."""

    def __init__(self, loss_pct: float, corr_pct: float = 0.0) -> None:
        super().__init__(loss_pct, corr_pct, "loss_pct")


class GilbertElliott:
    """netem ``loss gemodel p [r [1-h [1-k]]]`` [%]: a good and a bad state.

    p: good -> bad, r: bad -> good (default 100 - p), 1-h: loss in bad (default 100), 1-k: loss in
    good (default 0). As in the kernel, the packet's fate follows the state it arrives in, and the
    state then moves on; with 1-h = 100 and 1-k = 0 the loss bursts are geometric with mean 1/r.
    """

    def __init__(self, p_pct: float, r_pct: float | None = None, one_minus_h_pct: float = 100.0,
                 one_minus_k_pct: float = 0.0) -> None:
        self.p = _prob(p_pct, "gemodel p")
        self.r = _prob(100.0 - p_pct if r_pct is None else r_pct, "gemodel r")
        self.loss_bad = _prob(one_minus_h_pct, "gemodel 1-h")
        self.loss_good = _prob(one_minus_k_pct, "gemodel 1-k")
        self.bad = False

    def drop(self, rng: random.Random) -> bool:
        if self.bad:
            lost = rng.random() < self.loss_bad
            if rng.random() < self.r:
                self.bad = False
        else:
            lost = rng.random() < self.loss_good
            if rng.random() < self.p:
                self.bad = True
        return lost


class MarkovLoss:
    """netem ``loss state p13 [p31 [p32 [p23 [p14]]]]`` [%]: the 4-state model of Salsano et al.

    States: 1 reception in a gap, 2 reception in a burst, 3 loss in a burst, 4 isolated loss in a gap.
    Defaults as iproute2: p31 = 100 - p13, p32 = 0, p23 = 100, p14 = 0. A packet is lost when the chain
    enters state 3 or 4 (state 4 always returns to 1).
    """

    def __init__(self, p13: float, p31: float | None = None, p32: float = 0.0, p23: float = 100.0,
                 p14: float = 0.0) -> None:
        self.p13, self.p14 = _prob(p13, "state p13"), _prob(p14, "state p14")
        self.p31 = _prob(100.0 - p13 if p31 is None else p31, "state p31")
        self.p32, self.p23 = _prob(p32, "state p32"), _prob(p23, "state p23")
        if self.p13 + self.p14 > 1.0 or self.p31 + self.p32 > 1.0:
            raise LocalError("state: p13 + p14 and p31 + p32 must not exceed 100 %")
        self.state = 1

    def drop(self, rng: random.Random) -> bool:
        u, s = rng.random(), self.state
        if s == 1:
            s = 3 if u < self.p13 else 4 if u < self.p13 + self.p14 else 1
        elif s == 2:
            s = 3 if u < self.p23 else 2
        elif s == 3:
            s = 1 if u < self.p31 else 2 if u < self.p31 + self.p32 else 3
        else:
            s = 1
        self.state = s
        return s >= 3
