"""The two sans-IO cores on hand-made packets: session start, hold-last, stale, duplicate, malformed."""

from __future__ import annotations

import numpy as np
import pytest

from cloud_node.core import CloudCore
from common.codec import CommandPacket, Decoder, StatePacket, encode
from robot_node.core import RobotCore

Z = np.zeros(2)


def _cmd(seq: int, tau, e_in: float = 0.0) -> bytes:
    return encode(CommandPacket(seq, seq * 1000, -1, -1, e_in, np.asarray(tau, dtype=float)))


def _state(seq: int, q, dq, e_in: float = 0.0) -> bytes:
    return encode(StatePacket(seq, seq * 1000, -1, -1, e_in, np.asarray(dq, float), np.asarray(q, float)))


def test_robot_applies_nothing_before_the_first_command_and_sends_state(planar) -> None:
    robot = RobotCore.from_scenario(planar, np.array([0.5, 0.5]))
    out = robot.step(now_ns=0, inbox=[], q=np.array([0.1, 0.2]), dq=Z)
    np.testing.assert_array_equal(out.tau, Z)
    pkt = Decoder(2).decode(out.outbox[0])
    assert isinstance(pkt, StatePacket) and pkt.seq == 0
    np.testing.assert_array_equal(pkt.q, [0.1, 0.2])


def test_robot_holds_last_and_ignores_stale_duplicate_and_garbage(planar) -> None:
    robot = RobotCore.from_scenario(planar, np.array([0.5, 0.5]))
    robot.step(now_ns=0, inbox=[_cmd(5, [1.0, 2.0], e_in=3.0)], q=Z, dq=Z)
    out = robot.step(now_ns=1, inbox=[_cmd(4, [9.0, 9.0], e_in=1.0), _cmd(5, [8.0, 8.0]), b"\x00garbage"],
                     q=Z, dq=Z)
    np.testing.assert_array_equal(out.tau, [1.0, 2.0])  # dq = 0: no PC action, tau_r = tau_d
    c = robot.rx.counters
    assert (c.received, c.fresh, c.stale, c.duplicate, c.malformed) == (4, 1, 1, 1, 1)
    assert robot.port.e_peer == 3.0  # running max, the stale packet's 1.0 did not lower it
    echo = Decoder(2).decode(out.outbox[0])
    assert (echo.echo_seq, echo.echo_t_ns) == (5, 5000)


def test_robot_rejects_a_state_packet_as_malformed(planar) -> None:
    robot = RobotCore.from_scenario(planar, np.array([0.5, 0.5]))
    robot.step(now_ns=0, inbox=[_state(0, Z, Z)], q=Z, dq=Z)
    assert robot.rx.counters.malformed == 1 and "expected CommandPacket" in robot.rx.last_error


def test_cloud_idles_until_the_first_state_then_starts_at_the_robot_position(planar) -> None:
    cloud = CloudCore.from_scenario(planar)
    assert cloud.step(now_ns=0, inbox=[]).outbox == []
    out = cloud.step(now_ns=1, inbox=[_state(0, [0.6, -1.2], Z)])
    np.testing.assert_allclose(cloud.q_c, [0.6, -1.2])  # dq_rd = 0, tau_prev = 0: q_c stays
    cmd = Decoder(2).decode(out.outbox[0])
    assert isinstance(cmd, CommandPacket) and np.abs(cmd.tau).max() > 0  # the point is far away
    before = cloud.q_c.copy()
    cloud.step(now_ns=2, inbox=[])  # loss: hold-last velocity (zero) keeps q_c
    np.testing.assert_allclose(cloud.q_c, before)


def test_session_safe_mode_and_return(planar) -> None:
    robot = RobotCore.from_scenario(planar, np.array([0.5, 0.5]))
    dq = np.array([0.2, -0.1])
    out = robot.step(now_ns=0, inbox=[], q=Z, dq=dq)
    np.testing.assert_allclose(out.tau, -5.0 * dq)  # waiting: local damping only
    assert robot.state == "waiting" and robot.port.e_out == 0.0
    robot.step(now_ns=1, inbox=[_cmd(0, [1.0, 1.0], e_in=0.5)], q=Z, dq=dq)
    assert robot.state == "active" and robot.session_cycle == 1
    for k in range(19):  # 19 cycles without a fresh command: still active, hold-last
        out = robot.step(now_ns=2 + k, inbox=[_cmd(0, [9.0, 9.0])], q=Z, dq=Z)  # a duplicate is not fresh
        assert robot.state == "active"
    np.testing.assert_allclose(out.tau, [1.0, 1.0])
    out = robot.step(now_ns=30, inbox=[], q=Z, dq=dq)  # the 20th: safe mode
    assert robot.state == "safe"
    np.testing.assert_allclose(out.tau, -5.0 * dq)
    e_out = robot.port.e_out
    robot.step(now_ns=31, inbox=[], q=Z, dq=dq)
    assert robot.port.e_out == e_out  # the port is not stepped in safe mode
    robot.step(now_ns=32, inbox=[_cmd(1, [2.0, 2.0], e_in=0.7)], q=Z, dq=Z)
    assert robot.state == "active" and robot.port.e_peer == 0.7  # same session: energies carry on
    sm = robot.safe_mode_summary()
    assert (sm["entered"], sm["exited"], sm["max_latency_cycles"]) == (1, 1, 20)
    assert sm["events"] == [{"event": "enter", "cycle": 21, "latency_cycles": 20},
                            {"event": "exit", "cycle": 23, "duration_cycles": 2}]
    assert robot.command_success_rate() == pytest.approx(2 / 23)  # cycles 1..23 of the session


def test_cloud_idles_when_the_robot_is_lost_and_resumes(planar) -> None:
    cloud = CloudCore.from_scenario(planar)
    assert cloud.step(now_ns=0, inbox=[_state(0, [0.6, -1.2], [0.1, 0.0])]).outbox
    q_c = cloud.q_c.copy()
    outs = [cloud.step(now_ns=k, inbox=[]).outbox for k in range(1, 21)]
    assert all(outs[:19]) and outs[19] == [] and cloud.idle  # the 20th silent cycle: idle
    frozen = cloud.q_c.copy()
    cloud.step(now_ns=30, inbox=[])
    np.testing.assert_array_equal(cloud.q_c, frozen)  # no integration of a held velocity while idle
    assert not np.allclose(frozen, q_c)  # (it did integrate before)
    assert cloud.step(now_ns=31, inbox=[_state(1, [0.6, -1.2], Z)]).outbox and not cloud.idle
    assert [e["event"] for e in cloud.events] == ["robot lost", "robot back"]
