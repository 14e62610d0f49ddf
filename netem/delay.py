"""Delay with jitter and correlation: each packet's one-way delay, drawn from a seeded generator.

Distributions, all with mean ``delay`` and standard deviation ``jitter`` (netem's ``tabledist(mu,
sigma)``), except ``uniform``, which is netem's default ``delay ± jitter``:

* ``uniform``: U(delay - jitter, delay + jitter) (sigma = jitter/√3, as in netem);
* ``normal``: N(delay, jitter²);
* ``pareto``: a Pareto law of shape 3 (iproute2's table), shifted and scaled to mean 0, sigma 1;
* ``paretonormal``: 0.25·normal + 0.75·pareto, rescaled to sigma 1 (iproute2's mix);
* ``gamma``: a shifted gamma of shape ``gamma_shape`` (default 4), a common fit of Internet one-way
  delay: a floor of ``delay - √k·jitter`` plus Gamma(k, jitter/√k).

Correlation ``corr`` in [0, 1) follows netem: the random draw ``u`` is blended with the previous one,
``u = (1 - corr)·u_new + corr·u_prev``, before it is mapped to a delay; like netem's, this narrows the
spread as ``corr`` grows. Delays never go below zero.
"""

from __future__ import annotations

import math
import random
from statistics import NormalDist

from common.config.netem import DISTRIBUTIONS
from common.errors import LocalError

_PARETO_A = 3.0
_PARETO_MEAN = _PARETO_A / (_PARETO_A - 1.0)  # xm = 1
_PARETO_STD = math.sqrt(_PARETO_A / ((_PARETO_A - 1.0) ** 2 * (_PARETO_A - 2.0)))
_MIX = math.hypot(0.25, 0.75)
_UNIT_NORMAL = NormalDist()


class Delay:
    """One-way delay ``delay_ms`` [ms] with jitter ``jitter_ms`` [ms], ``corr_pct`` [%] correlation."""

    def __init__(self, delay_ms: float, jitter_ms: float = 0.0, distribution: str = "uniform", *,
                 corr_pct: float = 0.0, gamma_shape: float = 4.0) -> None:
        if delay_ms < 0 or jitter_ms < 0:
            raise LocalError(f"delay_ms and jitter_ms must be >= 0, got {delay_ms}, {jitter_ms}")
        if distribution not in DISTRIBUTIONS:
            raise LocalError(f"distribution {distribution!r} is not one of {DISTRIBUTIONS}")
        if not 0.0 <= corr_pct < 100.0:
            raise LocalError(f"corr_pct must lie in [0, 100), got {corr_pct}")
        if gamma_shape <= 0:
            raise LocalError(f"gamma_shape must be > 0, got {gamma_shape}")
        self.delay_ns = delay_ms * 1e6
        self.jitter_ns = jitter_ms * 1e6
        self.distribution = distribution
        self.rho = corr_pct / 100.0
        self.k = gamma_shape
        self._last_u: float | None = None
        self._last_u2: float | None = None

    def _u(self, rng: random.Random, second: bool = False) -> float:
        """A uniform draw in (0, 1), blended with the previous one when correlated."""
        u = rng.random()
        if self.rho:
            last = self._last_u2 if second else self._last_u
            if last is not None:
                u = (1.0 - self.rho) * u + self.rho * last
            if second:
                self._last_u2 = u
            else:
                self._last_u = u
        return min(max(u, 1e-12), 1.0 - 1e-12)

    def _standard(self, rng: random.Random) -> float:
        """A draw with mean 0 and sigma 1 (uniform: in [-1, 1]) of the chosen law."""
        d = self.distribution
        if d == "uniform":
            return 2.0 * self._u(rng) - 1.0
        if d == "normal":
            return _UNIT_NORMAL.inv_cdf(self._u(rng))
        if d == "pareto":
            return ((1.0 - self._u(rng)) ** (-1.0 / _PARETO_A) - _PARETO_MEAN) / _PARETO_STD
        if d == "paretonormal":
            p = ((1.0 - self._u(rng)) ** (-1.0 / _PARETO_A) - _PARETO_MEAN) / _PARETO_STD
            return (0.25 * _UNIT_NORMAL.inv_cdf(self._u(rng, second=True)) + 0.75 * p) / _MIX
        # gamma: shape k, unit scale, standardised; rng.gammavariate has no inverse CDF, so the
        # correlation blends its uniform through the Wilson-Hilferty approximation
        z = _UNIT_NORMAL.inv_cdf(self._u(rng))
        k = self.k
        g = k * max(0.0, 1.0 - 1.0 / (9.0 * k) + z / (3.0 * math.sqrt(k))) ** 3
        return (g - k) / math.sqrt(k)

    def sample_ns(self, rng: random.Random) -> int:
        """One packet's delay [ns]."""
        if self.jitter_ns == 0.0:
            return int(round(self.delay_ns))
        if self.distribution == "gamma" and not self.rho:
            x = (rng.gammavariate(self.k, 1.0) - self.k) / math.sqrt(self.k)  # exact when uncorrelated
        else:
            x = self._standard(rng)
        return max(0, int(round(self.delay_ns + self.jitter_ns * x)))
