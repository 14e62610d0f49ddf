"""Hostile traffic: the datagram factory's categories, and a live `tdpa run` under 100k of them."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from common.wire.codec import MAX_DOF, StatePacket, encode, max_payload
from common.wire.envelope import ROLE_CLOUD, ROLE_ROBOT, TAG_BYTES, HEADER_BYTES, Envelope, Security
from common.errors import EnvironmentFailure
from common.config.load import load_scenario
from common.wire.receiver import REASONS
from common.wire.shared_config import DIGEST_BYTES
from netem.spec import build_link
from tdpa.fuzz import CATEGORIES, HostileFactory, LoopbackSniffer, fuzz_run
from tdpa.lockstep import simulate

CONFIG = bytes(range(DIGEST_BYTES))  # any configuration digest both ends share

SEC = Security("mac", bytes(range(32)))


def test_every_category_is_dropped_under_its_reason() -> None:
    robot = Envelope(ROLE_ROBOT, SEC, 5, max_payload=max_payload(MAX_DOF), config=CONFIG)
    cloud = Envelope(ROLE_CLOUD, SEC, 6, max_payload=max_payload(MAX_DOF), config=CONFIG)
    state = robot.seal(encode(StatePacket(3, 0, -1, -1, 0.0, np.zeros(7), np.zeros(7))), seq=3, peer=6)
    command_like = cloud.seal(b"x" * 40, seq=1, peer=5)
    factory = HostileFactory(np.random.default_rng(1), HEADER_BYTES + max_payload(MAX_DOF) + TAG_BYTES)
    for category, reason in CATEGORIES.items():
        for _ in range(200):
            data, made = factory.make(category, state, command_like)
            assert made == category
            got = cloud.open(data)
            if category == "replay":
                assert got.seq == 3  # identical bytes: the receiver's replay window drops it
            else:
                assert got == reason, (category, got)


def test_without_captures_the_mutations_fall_back_to_garbage() -> None:
    factory = HostileFactory(np.random.default_rng(2), 230)
    assert factory.make("bitflip", None, None)[1] == "garbage"
    assert factory.make("reflected", b"x" * 40, None)[1] == "garbage"


class _HostileLink:
    """A lockstep link model: each genuine packet goes through ``inner`` as before, and ``per_packet``
    hostile datagrams made from it (or from the other direction's latest, ``shared``) go with it. A
    replay is released 1 ms after its original (never of a lost one: that copy would be genuine news)."""

    def __init__(self, inner, name: str, shared: dict, seed: int, per_packet: int = 3) -> None:
        self.inner, self.name, self.shared, self.per_packet = inner, name, shared, per_packet
        self.rng = np.random.default_rng(seed)
        self.factory = HostileFactory(self.rng, HEADER_BYTES + max_payload(MAX_DOF) + TAG_BYTES)
        self.sent: list[tuple[int, str]] = []  # (release [ns], the reason it must be dropped under)

    def transmit(self, now_ns: int, data: bytes) -> list[tuple[int, bytes]]:
        out = self.inner.transmit(now_ns, data)
        other = self.shared.get("down" if self.name == "up" else "up")
        self.shared[self.name] = data
        releases = list(out)
        for _ in range(self.per_packet):
            category = list(CATEGORIES)[int(self.rng.integers(len(CATEGORIES)))]
            if category == "replay" and not out:
                category = "garbage"
            hostile, category = self.factory.make(category, data, other)
            at = max(t for t, _ in out) + 1_000_000 if category == "replay" else now_ns + int(self.rng.integers(0, 5_000_000))
            releases.append((at, hostile))
            self.sent.append((at, CATEGORIES[category]))
        return releases

    def expected(self, until_ns: int) -> Counter:
        """Per reason, the hostile datagrams released by ``until_ns`` (the last step's time)."""
        return Counter(reason for t, reason in self.sent if t <= until_ns)


def test_hostile_datagrams_in_lockstep_are_each_dropped_under_their_reason_and_change_nothing() -> None:
    """Three hostile datagrams beside every genuine packet, both ways, through the FR3 preset's lossy,
    reordering link: each is dropped under the one reason of its kind, and the run is bit-identical to
    the clean run: no hostile datagram was applied."""
    sc = load_scenario("fr3-circle", overrides=["scenario.duration_s=2", "scenario.evaluation_start_s=1"])
    clean = simulate(sc)
    shared: dict = {}
    links = {d: _HostileLink(build_link(getattr(sc.netem, d), f"{sc.scenario.seed}/{d}", None), d, shared, seed)
             for d, seed in (("up", 1), ("down", 2))}
    run = simulate(sc, up=links["up"], down=links["down"])
    for name, values in clean.arrays.items():
        assert np.array_equal(values, run.arrays[name], equal_nan=True), name
    last_ns = (run.summary["steps"] - 1) * 1_000_000
    for d in ("up", "down"):
        before, after = clean.summary["packets"][d], run.summary["packets"][d]
        added = {reason: after[reason] - before[reason] for reason in REASONS}
        expected = links[d].expected(last_ns)
        assert added == {reason: expected[reason] for reason in REASONS}, d
        assert set(expected) == set(CATEGORIES.values()) and sum(expected.values()) > 5000


@pytest.mark.realtime
def test_a_live_run_under_100k_hostile_datagrams(tmp_path, free_base) -> None:
    """What only real sockets show: the nodes and the shim survive 100 000 hostile datagrams at all
    five ports, no datagram is counted under a reason its kind does not have, and none is applied.
    (That each is counted exactly is the lockstep test's above: a datagram the machine loses before a
    node reads it lowers a count here, whatever the code does.)"""
    try:
        LoopbackSniffer([1]).close()
    except EnvironmentFailure as exc:
        pytest.skip(str(exc))
    res = fuzz_run(tmp_path, base=free_base(), duration=12.0, packets=100_000, clean=False)
    assert res["sent"] >= 100_000 and set(res["sent_by_category"]) >= set(CATEGORIES)
    for node, reasons in res["check"].items():
        for reason, v in reasons.items():
            assert 0 < v["counted"] <= v["expected"], (node, reason, v)
    run = res["runs"]["attacked"]
    for node in ("robot", "cloud", "netem"):
        assert run[node]["ended"] == "signal SIGTERM"  # every node kept running until stopped, once all was read
    robot, cloud = run["robot"], run["cloud"]
    assert robot["stable"] and robot["passivity_ok"] and cloud["passivity_ok"] and run[""]["passivity_ok"]
    # no hostile datagram was applied: one session each way, nothing out of order, the genuine packets flowing
    assert robot["session"]["cloud_sessions"] == cloud["session"]["robot_sessions"] == 1
    for s in (robot, cloud):
        p = s["packets"]
        assert p["fresh"] > 0 and p["stale"] == p["malformed"] == p["other_session"] == p["mode_mismatch"] == 0
