"""netem models and the virtual channel: seeded, bounded, counted."""

from __future__ import annotations

import random
import statistics

import pytest

from common.config import LinkSection
from common.errors import LocalError
from netem.channel import VirtualChannel
from netem.delay import Delay
from netem.link import Link
from netem.loss import RandomLoss

MS = 1_000_000


def test_constant_delay_is_exact() -> None:
    link = Link(Delay(50.0), RandomLoss(0.0), seed=1)
    assert [link.transmit(t, 10) for t in (0, 7 * MS)] == [[50 * MS], [57 * MS]]


def test_uniform_jitter_stays_in_bounds_and_centres() -> None:
    d, rng = Delay(40.0, 2.0, "uniform"), random.Random(3)
    samples = [d.sample_ns(rng) / MS for _ in range(20000)]
    assert 38.0 <= min(samples) and max(samples) <= 42.0
    assert statistics.mean(samples) == pytest.approx(40.0, abs=0.05)


def test_normal_jitter_has_its_sigma_and_never_goes_negative() -> None:
    d, rng = Delay(40.0, 4.0, "normal"), random.Random(4)
    samples = [d.sample_ns(rng) / MS for _ in range(20000)]
    assert statistics.pstdev(samples) == pytest.approx(4.0, rel=0.05)
    near_zero = Delay(1.0, 5.0, "normal")
    assert min(near_zero.sample_ns(rng) for _ in range(5000)) == 0


def test_loss_rate_and_seeded_determinism() -> None:
    cfg = LinkSection(delay_ms=10.0, jitter_ms=1.0, loss_pct=3.0)
    a, b = Link.from_config(cfg, "7/up"), Link.from_config(cfg, "7/up")
    runs = [[x.transmit(k * MS, 10) for k in range(20000)] for x in (a, b)]
    assert runs[0] == runs[1]
    lost = sum(1 for r in runs[0] if not r) / 20000
    assert lost == pytest.approx(0.03, abs=0.005)
    other = Link.from_config(cfg, "7/down")
    assert [other.transmit(k * MS, 10) for k in range(200)] != runs[0][:200]


def test_bad_model_parameters_are_local_errors() -> None:
    with pytest.raises(LocalError, match="distribution"):
        Delay(1.0, 1.0, "pareto-ish")
    with pytest.raises(LocalError, match=">= 0"):
        Delay(-1.0)
    with pytest.raises(LocalError, match="loss_pct"):
        RandomLoss(101.0)


class _Script:
    """A fake link: release offsets [ns] per packet, from a list."""

    def __init__(self, offsets: list[list[int]]) -> None:
        self.offsets = offsets
        self.i = 0

    def transmit(self, now_ns: int, size: int) -> list[int]:
        out = [now_ns + o for o in self.offsets[self.i]]
        self.i += 1
        return out


def test_channel_releases_in_time_order_and_counts() -> None:
    ch = VirtualChannel(_Script([[30], [], [10, 20], [10]]))
    for k, data in enumerate([b"a", b"b", b"c", b"d"]):
        ch.send(k, data)
    assert ch.receive(12) == [b"c"]  # c released at 12 (and 22); d at 13 not yet
    assert ch.in_flight == 3
    assert ch.receive(100) == [b"d", b"c", b"a"]
    c = ch.counters
    assert (c.sent, c.delivered, c.lost, c.duplicated) == (4, 4, 1, 1)


def test_spec_in_tc_netem_words() -> None:
    from netem.spec import parse_spec

    assert parse_spec("delay 40ms 2ms loss 3%") == LinkSection(40.0, 2.0, "uniform", 3.0)
    assert parse_spec("delay 1.5s distribution normal") == LinkSection(1500.0, 0.0, "normal", 0.0)
    assert parse_spec("loss 0.5 delay 500us") == LinkSection(0.5, 0.0, "uniform", 0.5)
    assert parse_spec("") == LinkSection()


@pytest.mark.parametrize("spec, message", [
    ("dealy 40ms", "unknown word 'dealy' \\(did you mean 'delay'\\?\\); valid: delay, loss, distribution"),
    ("delay 40", "'40' is not a time"),
    ("delay", "'delay' needs a time"),
    ("loss", "'loss' needs a percentage"),
    ("loss 120%", "must lie in \\[0, 100\\]"),
    ("loss x%", "'x%' is not a percentage"),
    ("delay 4ms distribution pareto", "distribution 'pareto' is not one of uniform, normal"),
])
def test_bad_specs_name_the_token(spec: str, message: str) -> None:
    from common.errors import ConfigError
    from netem.spec import parse_spec

    with pytest.raises(ConfigError, match=message):
        parse_spec(spec)
