"""The two sans-IO cores on hand-made packets: session start, hold-last, stale, replays, hostile
datagrams, and the session rules when a peer restarts."""

from __future__ import annotations

import numpy as np
import pytest

from cloud_node.core import CloudCore
from common.wire.codec import CommandPacket, StatePacket, encode, max_payload
from common.config.load import load_scenario
from common.wire.shared_config import SharedConfig
from common.wire.envelope import ROLE_CLOUD, ROLE_ROBOT, Envelope, Security
from robot_node.core import RobotCore

Z = np.zeros(2)
SEC = Security("mac", bytes(range(32)))
ROBOT, CLOUD = 0x1111, 0x2222  # the session ids of the cores under test


CONFIG = SharedConfig.of(load_scenario("planar-fig5"), 2).digest()  # what the cores of the planar fixture share

def _robot(planar, session: int = ROBOT) -> RobotCore:
    return RobotCore.from_scenario(planar, np.array([0.5, 0.5]), SEC, session)


def _cloud(planar, session: int = CLOUD) -> CloudCore:
    return CloudCore.from_scenario(planar, SEC, session)


def _cmd(seq: int, tau, e_in: float = 0.0, *, cloud: int = CLOUD, to: int = ROBOT, sec: Security = SEC) -> bytes:
    """A command as a cloud process with session ``cloud`` sends it to robot session ``to``."""
    payload = encode(CommandPacket(seq, seq * 1000, -1, -1, e_in, np.asarray(tau, dtype=float)))
    return Envelope(ROLE_CLOUD, sec, cloud, max_payload=max_payload(2), config=CONFIG).seal(payload, seq=seq, peer=to)


def _state(seq: int, q, dq, e_in: float = 0.0, *, robot: int = ROBOT, to: int = 0) -> bytes:
    """A state as a robot process with session ``robot`` sends it, in session with cloud ``to``."""
    payload = encode(StatePacket(seq, seq * 1000, -1, -1, e_in, np.asarray(dq, float), np.asarray(q, float)))
    return Envelope(ROLE_ROBOT, SEC, robot, max_payload=max_payload(2), config=CONFIG).seal(payload, seq=seq, peer=to)


def _open(data: bytes, role: int, session: int):
    """What the peer reads out of a core's datagram: (frame, decoded packet)."""
    from common.wire.codec import Decoder

    frame = Envelope(role, SEC, session, max_payload=max_payload(2), config=CONFIG).open(data)
    return frame, Decoder(2).decode(frame.payload)


def test_robot_applies_nothing_before_the_first_command_and_sends_state(planar) -> None:
    robot = _robot(planar)
    out = robot.step(now_ns=0, inbox=[], q=np.array([0.1, 0.2]), dq=Z)
    np.testing.assert_array_equal(out.tau, Z)
    frame, pkt = _open(out.outbox[0], ROLE_CLOUD, CLOUD)
    assert (frame.sender, frame.peer) == (ROBOT, 0)  # in session with no cloud yet
    assert isinstance(pkt, StatePacket) and pkt.seq == 0
    np.testing.assert_array_equal(pkt.q, [0.1, 0.2])


def test_robot_books_the_torque_the_actuators_can_apply(planar) -> None:
    """A command beyond the torque limits: the observer books the clipped torque, not the commanded
    one (energy the robot never received), and what the PC outputs stays within the limits."""
    robot = _robot(planar)
    ts = planar.scenario.ts_s
    bounds = (np.array([-2.0, -2.0]), np.array([2.0, 2.0]))
    out = robot.step(now_ns=0, inbox=[_cmd(0, [50.0, 1.0], e_in=10.0)], q=Z, dq=np.array([1.0, 0.0]),
                     tau_bounds=bounds)
    assert robot.port.e_out == pytest.approx(ts * 2.0)  # 2 N·m at 1 rad/s, not 50
    np.testing.assert_array_equal(out.tau, [2.0, 1.0])  # the energy was there: no PC
    robot = _robot(planar)
    out = robot.step(now_ns=0, inbox=[_cmd(0, [50.0, -50.0])], q=Z, dq=np.array([1.0, -0.01]), tau_bounds=bounds)
    assert robot.port.e_out == pytest.approx(ts * 2.02)
    assert np.all(out.tau >= bounds[0]) and np.all(out.tau <= bounds[1]) and robot.port.w == pytest.approx(0.0)


def test_robot_holds_last_and_drops_stale_replayed_and_garbage(planar) -> None:
    robot = _robot(planar)
    robot.step(now_ns=0, inbox=[_cmd(5, [1.0, 2.0], e_in=3.0)], q=Z, dq=Z)
    out = robot.step(now_ns=1, inbox=[_cmd(4, [9.0, 9.0], e_in=1.0), _cmd(5, [8.0, 8.0]), b"\x00garbage"],
                     q=Z, dq=Z)
    np.testing.assert_array_equal(out.tau, [1.0, 2.0])  # dq = 0: no PC action, tau_r = tau_d
    c = robot.rx.counters
    assert (c.received, c.fresh, c.stale, c.replayed, c.bad_version) == (4, 1, 1, 1, 1)
    assert robot.port.e_peer == 3.0  # running max, the stale packet's 1.0 did not lower it
    frame, echo = _open(out.outbox[0], ROLE_CLOUD, CLOUD)
    assert (echo.echo_seq, echo.echo_t_ns, frame.peer) == (5, 5000, CLOUD)


@pytest.mark.parametrize(("datagram", "reason"), [
    (_state(0, Z, Z), "wrong_role"),  # a robot's own kind of packet, e.g. reflected back at it
    (_cmd(0, Z, sec=Security("mac", bytes(32))), "forged"),  # another key
    (_cmd(0, Z, sec=Security("insecure")), "unauthenticated"),
    (_cmd(0, Z, to=0x9999), "other_session"),  # computed for another robot process
    (_cmd(0, Z)[:-1], "truncated"),
    (_cmd(0, Z)[:-1] + bytes([_cmd(0, Z)[-1] ^ 1]), "forged"),  # one bit of the tag
    (b"\xa1" + bytes(5000), "oversize"),
])
def test_robot_drops_hostile_datagrams_under_their_reason(planar, datagram: bytes, reason: str) -> None:
    robot = _robot(planar)
    out = robot.step(now_ns=0, inbox=[datagram], q=Z, dq=np.array([0.2, 0.0]))
    assert robot.state == "waiting" and robot.rx.counters.fresh == 0
    assert robot.rx.counters.dropped()[reason] == 1 and sum(robot.rx.counters.dropped().values()) == 1
    np.testing.assert_allclose(out.tau, [-1.0, 0.0])  # local damping only


def test_an_authenticated_but_wrong_kind_of_payload_is_malformed(planar) -> None:
    robot = _robot(planar)
    payload = encode(StatePacket(0, 0, -1, -1, 0.0, Z, Z))
    datagram = Envelope(ROLE_CLOUD, SEC, CLOUD, max_payload=max_payload(2), config=CONFIG).seal(payload, seq=0, peer=ROBOT)
    robot.step(now_ns=0, inbox=[datagram], q=Z, dq=Z)
    assert robot.rx.counters.malformed == 1 and "expected a CommandPacket" in robot.rx.last_error


def test_cloud_idles_until_the_first_state_then_starts_at_the_robot_position(planar) -> None:
    cloud = _cloud(planar)
    assert cloud.step(now_ns=0, inbox=[]).outbox == []
    out = cloud.step(now_ns=1, inbox=[_state(0, [0.6, -1.2], Z)])
    np.testing.assert_allclose(cloud.q_c, [0.6, -1.2])  # dq_rd = 0, tau_prev = 0: q_c stays
    frame, cmd = _open(out.outbox[0], ROLE_ROBOT, ROBOT)
    assert frame.peer == ROBOT and isinstance(cmd, CommandPacket) and np.abs(cmd.tau).max() > 0
    before = cloud.q_c.copy()
    cloud.step(now_ns=2, inbox=[])  # loss: hold-last velocity (zero) keeps q_c
    np.testing.assert_allclose(cloud.q_c, before)


def test_session_safe_mode_and_return(planar) -> None:
    robot = _robot(planar)
    dq = np.array([0.2, -0.1])
    out = robot.step(now_ns=0, inbox=[], q=Z, dq=dq)
    np.testing.assert_allclose(out.tau, -5.0 * dq)  # waiting: local damping only
    assert robot.state == "waiting" and robot.port.e_out == 0.0
    robot.step(now_ns=1, inbox=[_cmd(0, [1.0, 1.0], e_in=0.5)], q=Z, dq=dq)
    assert robot.state == "active" and robot.session_cycle == 1
    for k in range(19):  # 19 cycles without a fresh command: still active, hold-last
        out = robot.step(now_ns=2 + k, inbox=[_cmd(0, [9.0, 9.0])], q=Z, dq=Z)  # a replay is not fresh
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
    assert (robot.link.fresh_cycles, robot.cycle - robot.session_cycle) == (2, 23)  # of cycles 1..23 of the session


def test_a_restarted_cloud_starts_a_new_session_with_zero_energies(planar) -> None:
    robot = _robot(planar)
    dq = np.array([0.3, 0.0])
    robot.step(now_ns=0, inbox=[_cmd(0, [1.0, 0.0], e_in=50.0)], q=Z, dq=dq)
    for k in range(1, 30):  # the old cloud is gone: safe mode after 20 cycles
        robot.step(now_ns=k, inbox=[], q=Z, dq=dq)
    assert robot.state == "safe" and robot.port.e_peer == 50.0
    late = _cmd(1, [5.0, 0.0], e_in=60.0)  # the old cloud's last packet, delayed in the network
    robot.step(now_ns=30, inbox=[_cmd(0, [0.0, 0.0], cloud=0x3333, to=0x9999)], q=Z, dq=dq)
    assert robot.state == "safe"  # a new cloud, but not yet talking to us: no session yet
    robot.step(now_ns=31, inbox=[_cmd(0, [1.0, 0.0], e_in=0.0, cloud=0x3333)], q=Z, dq=dq)
    assert robot.state == "active" and robot.cloud_session == 0x3333
    assert robot.port.e_peer == 0.0  # the old cloud's 50 J are not credited in the new session
    # with nothing credited, the PC dissipates what the command would inject: tau_r = tau_d - alpha dq
    out = robot.step(now_ns=32, inbox=[_cmd(1, [1.0, 0.0], e_in=0.0, cloud=0x3333)], q=Z, dq=dq)
    assert robot.port.w >= 0.0 and out.tau[0] < 1.0
    robot.step(now_ns=33, inbox=[late], q=Z, dq=dq)
    assert robot.rx.counters.other_session == 2 and robot.port.e_peer == 0.0  # the retired session's
    assert [e["event"] for e in robot.events] == ["enter", "new session", "exit"]
    frame, _ = _open(robot.step(now_ns=34, inbox=[], q=Z, dq=dq).outbox[0], ROLE_CLOUD, 0x3333)
    assert frame.peer == 0x3333


def test_cloud_credits_robot_energy_only_once_the_robot_talks_to_it(planar) -> None:
    cloud = _cloud(planar)
    cloud.step(now_ns=0, inbox=[_state(0, [0.6, -1.2], Z, e_in=40.0, to=0x7777)])  # for an old cloud
    assert cloud.started and cloud.port.e_peer == 0.0
    cloud.step(now_ns=1, inbox=[_state(1, [0.6, -1.2], Z, e_in=0.2, to=CLOUD)])
    assert cloud.port.e_peer == 0.2


def test_a_restarted_robot_starts_a_new_cloud_session(planar) -> None:
    cloud = _cloud(planar)
    for k in range(5):
        cloud.step(now_ns=k, inbox=[_state(k, [0.6, -1.2], [0.1, 0.0], e_in=1.0 + k, to=CLOUD)])
    assert cloud.port.e_peer == 5.0 and not np.allclose(cloud.q_c, [0.6, -1.2])
    out = cloud.step(now_ns=10, inbox=[_state(0, [0.1, 0.2], Z, robot=0x4444)])
    assert cloud.robot_session == 0x4444 and cloud.port.e_peer == 0.0
    np.testing.assert_allclose(cloud.q_c, [0.1, 0.2])  # q_c = q_r of the new robot
    frame, cmd = _open(out.outbox[0], ROLE_ROBOT, 0x4444)
    assert frame.peer == 0x4444 and cmd.e_in == cloud.port.e_in
    cloud.step(now_ns=11, inbox=[_state(5, [0.6, -1.2], Z, e_in=9.0, to=CLOUD)])  # the old robot's late packet
    assert cloud.rx.counters.other_session == 1 and cloud.port.e_peer == 0.0
    assert [e["event"] for e in cloud.events] == ["new session"]


def test_cloud_idles_when_the_robot_is_lost_and_resumes(planar) -> None:
    cloud = _cloud(planar)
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


def test_each_step_says_whether_a_fresh_packet_arrived(planar) -> None:
    """What the carriers record per cycle comes from the step, not from the receiver's counters."""
    robot, cloud = _robot(planar), _cloud(planar)
    assert not robot.step(now_ns=0, inbox=[], q=Z, dq=Z).fresh
    assert robot.step(now_ns=1, inbox=[_cmd(0, [1.0, 1.0])], q=Z, dq=Z).fresh
    assert not robot.step(now_ns=2, inbox=[_cmd(0, [1.0, 1.0])], q=Z, dq=Z).fresh  # a replay
    assert not cloud.step(now_ns=0, inbox=[]).fresh
    assert cloud.step(now_ns=1, inbox=[_state(0, Z, Z)]).fresh
