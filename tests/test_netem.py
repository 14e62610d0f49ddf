"""netem models and the virtual channel: seeded, bounded, counted."""

from __future__ import annotations

import random
import statistics

import pytest

from common.config.netem import LinkSection
from common.errors import LocalError
from netem.channel import VirtualChannel
from netem.delay import Delay
from netem.link import Link
from netem.loss import RandomLoss
from netem.spec import build_link

MS = 1_000_000


def test_constant_delay_is_exact() -> None:
    link = Link(Delay(50.0), RandomLoss(0.0), seed=1)
    assert [link.transmit(t, b"x") for t in (0, 7 * MS)] == [[(50 * MS, b"x")], [(57 * MS, b"x")]]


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
    a, b = build_link(cfg, "7/up"), build_link(cfg, "7/up")
    runs = [[x.transmit(k * MS, b"p") for k in range(20000)] for x in (a, b)]
    assert runs[0] == runs[1]
    lost = sum(1 for r in runs[0] if not r) / 20000
    assert lost == pytest.approx(0.03, abs=0.005)
    other = build_link(cfg, "7/down")
    assert [other.transmit(k * MS, b"p") for k in range(200)] != runs[0][:200]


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

    def transmit(self, now_ns: int, data: bytes) -> list[tuple[int, bytes]]:
        out = [(now_ns + o, data) for o in self.offsets[self.i]]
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

    assert parse_spec("delay 40ms 2ms loss 3%").section() == LinkSection(40.0, 2.0, "uniform", 3.0)
    assert parse_spec("delay 1.5s distribution normal").section() == LinkSection(1500.0, 0.0, "normal", 0.0)
    assert parse_spec("loss 0.5 delay 500us").section() == LinkSection(0.5, 0.0, "uniform", 0.5)
    assert parse_spec("").section() == LinkSection()
    full = parse_spec("delay 40ms 4ms 25% distribution normal loss gemodel 1% 10% 70% 0.1% "
                      "duplicate 0.1% reorder 5% 50% gap 3 corrupt 0.2% rate 10mbit 20 order reorder")
    assert (full.delay_corr_pct, full.loss_model, full.loss_args) == (25.0, "gemodel", (1.0, 10.0, 70.0, 0.1))
    assert (full.duplicate, full.reorder, full.reorder_gap, full.corrupt) == ((0.1, 0.0), (5.0, 50.0), 3, (0.2, 0.0))
    assert (full.rate_bps, full.overhead_bytes, full.order) == (10e6, 20, "reorder")
    assert parse_spec("loss state 1% 30% 5% 40% 0.5%").loss_args == (1.0, 30.0, 5.0, 40.0, 0.5)
    assert parse_spec("rate 100kbps").rate_bps == 800e3


@pytest.mark.parametrize("spec, message", [
    ("dealy 40ms", "unknown word 'dealy' \\(did you mean 'delay'\\?\\); valid: delay, distribution, loss"),
    ("delay 40", "'40' is not a time"),
    ("delay", "'nothing' is not a time"),
    ("loss", "loss needs a percentage or a model"),
    ("loss gemodl 1%", "did you mean 'gemodel'"),
    ("loss 120%", "must lie in \\[0, 100\\]"),
    ("loss x%", "loss needs a percentage or a model"),
    ("delay 4ms distribution paretto", "distribution 'paretto' is not one of uniform, normal, pareto"),
    ("rate 10mbits", "is not a rate"),
    ("reorder 5%", "reorder needs a delay"),
    ("delay 5ms reorder 5% gap x", "gap needs a whole number"),
    ("order random", "order 'random' is not one of keep, reorder"),
])
def test_bad_specs_name_the_token(spec: str, message: str) -> None:
    from common.errors import ConfigError
    from netem.spec import parse_spec

    with pytest.raises(ConfigError, match=message):
        parse_spec(spec)


def test_config_table_takes_spec_words_and_a_trace(tmp_path) -> None:
    trace = tmp_path / "trace.csv"
    trace.write_text("0,5\n1,50\n")
    link = build_link(LinkSection(spec="delay 5ms loss 100%"), 0)
    assert link.transmit(0, b"x") == []
    link = build_link(LinkSection(trace_csv="trace.csv"), 0, str(tmp_path))
    assert link.transmit(1_500_000_000, b"x") == [(1_550_000_000, b"x")]


def test_config_table_fields_match_the_spec_words() -> None:
    fields = LinkSection(delay_ms=40.0, jitter_ms=4.0, delay_corr_pct=25.0, distribution="normal",
                         loss_model="gemodel", loss_args=(1.0, 10.0), duplicate_pct=1.0, reorder_pct=5.0,
                         reorder_gap=3, corrupt_pct=0.5, rate_bps=1e7, overhead_bytes=20)
    words = LinkSection(spec="delay 40ms 4ms 25% distribution normal loss gemodel 1% 10% duplicate 1% "
                             "reorder 5% gap 3 corrupt 0.5% rate 10mbit 20")
    a, b = build_link(fields, 4), build_link(words, 4)
    assert [a.transmit(k * MS, b"p" * 50) for k in range(3000)] == [b.transmit(k * MS, b"p" * 50) for k in range(3000)]
    from common.errors import ConfigError
    with pytest.raises(ConfigError, match="loss_model 'state' needs loss_args"):
        LinkSection(loss_model="state")
    with pytest.raises(ConfigError, match="schedule = 'walk' is not valid"):
        LinkSection(schedule="walk")
