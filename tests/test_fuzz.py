"""Hostile traffic: the datagram factory's categories, and a live `tdpa run` under 100k of them."""

from __future__ import annotations

import numpy as np
import pytest

from common.codec import StatePacket, encode, max_payload
from common.envelope import ROLE_CLOUD, ROLE_ROBOT, TAG_BYTES, HEADER_BYTES, Envelope, Security
from common.errors import LocalError
from nodes import machine_stall_ms, scheduling_stall
from tdpa.fuzz import CATEGORIES, HostileFactory, LoopbackSniffer, fuzz_run

SEC = Security("mac", bytes(range(32)))


def test_every_category_is_dropped_under_its_reason() -> None:
    robot = Envelope(ROLE_ROBOT, SEC, 5, max_payload=max_payload(7))
    cloud = Envelope(ROLE_CLOUD, SEC, 6, max_payload=max_payload(7))
    state = robot.seal(encode(StatePacket(3, 0, -1, -1, 0.0, np.zeros(7), np.zeros(7))), seq=3, peer=6)
    command_like = cloud.seal(b"x" * 40, seq=1, peer=5)
    factory = HostileFactory(np.random.default_rng(1), HEADER_BYTES + max_payload(7) + TAG_BYTES)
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


def _logs(tmp_path, robot: np.ndarray, cloud: np.ndarray):
    for node, t in (("robot", robot), ("cloud", cloud)):
        (tmp_path / node).mkdir(parents=True)
        np.savez(tmp_path / node / "log.npz", t_clock=t)
    return tmp_path


def test_a_freeze_of_the_machine_is_told_from_a_slow_node(tmp_path) -> None:
    grid = np.arange(1000) * 1e-3
    paused = np.concatenate([grid[:500], grid[589:]])  # one 90 ms pause of the robot's loop
    disturbed = np.concatenate([grid[:500], 0.5 + np.arange(30) * 3e-3, grid[590:]])  # cloud cycles 3 ms apart
    assert machine_stall_ms(_logs(tmp_path / "a", paused, disturbed)) == {"robot": pytest.approx(90.0), "cloud": 0.0}
    assert machine_stall_ms(_logs(tmp_path / "b", paused, grid))["robot"] == 0.0  # the cloud kept time: the robot's own
    assert machine_stall_ms(_logs(tmp_path / "c", grid, disturbed))["robot"] == 0.0  # no pause to explain


@pytest.mark.realtime
def test_a_live_run_under_100k_hostile_datagrams(tmp_path, free_base) -> None:
    try:
        LoopbackSniffer([1]).close()
    except LocalError as exc:
        pytest.skip(str(exc))
    res = fuzz_run(tmp_path, base=free_base(), duration=20.0, packets=100_000)
    assert res["sent"] >= 100_000
    assert res["all_counted"], res["check"]  # every hostile datagram under its reason, exactly
    assert set(res["sent_by_category"]) >= set(CATEGORIES)
    clean, attacked = res["runs"]["clean"], res["runs"]["attacked"]
    for node in ("robot", "cloud", "netem"):
        assert attacked[node]["ended"] == "duration"  # every node kept running to its end
    r, rc = attacked["robot"], clean["robot"]
    assert r["stable"] and r["passivity_ok"] and attacked["cloud"]["passivity_ok"] and attacked[""]["passivity_ok"]
    # within the noise of the clean run: deadline misses, runs of misses, success rate, tracking
    frozen_ms = machine_stall_ms(tmp_path / "attacked")  # [ms] = slots of the 1 ms period
    for node in ("robot", "cloud"):
        a, c = attacked[node]["loop"], clean[node]["loop"]
        # a freeze of the VM stops both processes at once; time it steals may be booked to the thread as
        # CPU time, so it can show as a long cycle in one node and as a gap between cycles in the other,
        # or as cycles 1.5-6 ms apart there: the misses such a freeze explains are not the attack's
        frozen = frozen_ms[node]
        assert a["missed_deadlines"] - frozen <= 2 * c["missed_deadlines"] + 100, (a, c, frozen)
        assert (a["max_consecutive_missed"] - frozen < 20
                or scheduling_stall(attacked["robot"], attacked["cloud"])), (node, a, frozen)
    assert r["command_success_rate"]["overall"] >= rc["command_success_rate"]["overall"] - 0.02
    assert abs(attacked[""]["mse_m2"] / clean[""]["mse_m2"] - 1.0) < 0.2
