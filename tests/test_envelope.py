"""The authenticated frame, the replay window and key files: every alteration is caught, nothing raises."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from common.wire.codec import StatePacket, encode, max_payload
from common.wire.envelope import HEADER_BYTES, ROLE_CLOUD, ROLE_ROBOT, Envelope, Frame, Security
from common.errors import ConfigError
from common.wire.keyfile import generate_key, read_key, security_from_options, write_key
from common.wire.replay_window import ReplayWindow
from common.wire.shared_config import DIGEST_BYTES

CONFIG = bytes(range(DIGEST_BYTES))  # any configuration digest both ends share

KEY = bytes(range(32))
MODES = [Security("mac", KEY), Security("encrypt", KEY), Security("insecure")]
PAYLOAD = encode(StatePacket(7, 123, -1, -1, 0.5, np.arange(7.0), np.ones(7)))


def _pair(sec: Security) -> tuple[Envelope, Envelope]:
    return (Envelope(ROLE_ROBOT, sec, 0xAA, max_payload=max_payload(7), config=CONFIG),
            Envelope(ROLE_CLOUD, sec, 0xBB, max_payload=max_payload(7), config=CONFIG))


@pytest.mark.parametrize("sec", MODES, ids=lambda s: s.mode)
def test_seal_then_open_round_trips(sec: Security) -> None:
    robot, cloud = _pair(sec)
    data = robot.seal(PAYLOAD, seq=7, peer=0xBB)
    assert len(data) <= robot.max_datagram
    assert cloud.open(data) == Frame(0xAA, 0xBB, 7, PAYLOAD, CONFIG)
    if sec.mode == "encrypt":
        assert PAYLOAD not in data  # the codec bytes do not travel in clear


@pytest.mark.parametrize("sec", MODES[:2], ids=lambda s: s.mode)
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_any_change_after_the_fixed_prefix_is_forged(sec: Security, data) -> None:
    robot, cloud = _pair(sec)
    frame = bytearray(robot.seal(PAYLOAD, seq=7, peer=0xBB))
    i = data.draw(st.integers(4, len(frame) - 1))  # session ids, seq, body and tag
    frame[i] ^= data.draw(st.integers(1, 255))
    assert cloud.open(bytes(frame)) == "forged"


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=400))
def test_open_never_raises_on_random_bytes(blob: bytes) -> None:
    for sec in MODES:
        out = _pair(sec)[1].open(blob)
        assert isinstance(out, (Frame, str))
        if sec.mode != "insecure":
            assert not isinstance(out, Frame)  # random bytes never authenticate


def test_each_header_check_names_its_reason() -> None:
    robot, cloud = _pair(MODES[0])
    good = robot.seal(PAYLOAD, seq=1, peer=0xBB)
    assert cloud.open(good[:10]) == "truncated" and cloud.open(good[:-3]) == "truncated"
    assert cloud.open(b"\x01" + good[1:]) == "bad_version"
    assert cloud.open(good + bytes(cloud.max_datagram)) == "oversize"
    assert robot.open(good) == "wrong_role"  # reflected back to its sender
    assert cloud.open(_pair(MODES[2])[0].seal(PAYLOAD, seq=1, peer=0)) == "unauthenticated"
    assert cloud.open(_pair(MODES[1])[0].seal(PAYLOAD, seq=1, peer=0)) == "mode_mismatch"
    assert _pair(MODES[2])[1].open(good) == "mode_mismatch"
    other_key = Envelope(ROLE_ROBOT, Security("mac", bytes(32)), 0xAA, max_payload=max_payload(7), config=CONFIG)
    assert cloud.open(other_key.seal(PAYLOAD, seq=1, peer=0xBB)) == "forged"


def test_a_mac_of_one_session_does_not_verify_in_another() -> None:
    robot, cloud = _pair(MODES[0])
    frame = bytearray(robot.seal(PAYLOAD, seq=1, peer=0xBB))
    frame[4:12] = (0xAC).to_bytes(8, "little")  # claim another sender session with the same tag
    assert cloud.open(bytes(frame)) == "forged"
    assert len(frame) - HEADER_BYTES - len(PAYLOAD) == 16


def test_replay_window() -> None:
    w = ReplayWindow(8)
    assert [w.admit(s) for s in (5, 3, 3, 5, 6, 2)] == ["newest", "late", "replayed", "replayed", "newest", "late"]
    assert w.admit(20) == "newest" and w.admit(12) == "too_old" and w.admit(13) == "late"
    assert w.admit(100) == "newest" and w.admit(99) == "late" and w.admit(100) == "replayed"


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 300), max_size=200))
def test_replay_window_admits_each_seq_at_most_once(seqs: list[int]) -> None:
    w = ReplayWindow(64)
    admitted = [s for s in seqs if w.admit(s) in ("newest", "late")]
    assert len(admitted) == len(set(admitted))


def test_key_files(tmp_path) -> None:
    path = write_key(tmp_path / "k", generate_key())
    assert os.stat(path).st_mode & 0o777 == 0o600 and len(read_key(path)) == 32
    with pytest.raises(ConfigError, match="exists"):
        write_key(path, generate_key())
    os.chmod(path, 0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        read_key(path)
    bad = tmp_path / "bad"
    bad.write_text("not hex")
    bad.chmod(0o600)
    with pytest.raises(ConfigError, match="64 hex digits"):
        read_key(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        read_key(tmp_path / "missing")
    with pytest.raises(ConfigError, match="--key-file"):
        security_from_options(None, insecure=False, encrypt=False)
    with pytest.raises(ConfigError, match="exclude"):
        security_from_options(None, insecure=True, encrypt=True)
    assert security_from_options(None, insecure=True, encrypt=False).mode == "insecure"


# --- the tele-operation topology: Role.OPERATOR and Envelope(peer_role=...) ---

from common.errors import LocalError  # noqa: E402
from common.wire.codec import OperatorPacket, SlavePacket  # noqa: E402
from common.wire.envelope import ROLE_NAMES, ROLE_OPERATOR, Role  # noqa: E402

OP_PAYLOAD = encode(OperatorPacket(3, 123, -1, -1, 0.25, 1, 2, np.arange(7.0), np.ones(7)))
SLAVE_PAYLOAD = encode(SlavePacket(4, 456, 3, 123, 0.5, 1, 2, 2, -np.arange(7.0), np.zeros(7)))


def test_the_operator_role_is_3_and_named() -> None:
    assert Role.OPERATOR == ROLE_OPERATOR == 3
    assert ROLE_NAMES[ROLE_OPERATOR] == "operator"
    assert {int(r) for r in Role} == {1, 2, 3}  # all fit the flags' bits 0-1


def _teleop_pair(sec: Security) -> tuple[Envelope, Envelope]:
    """(the slave robot's envelope, the operator's): the robot talks to an operator."""
    return (Envelope(ROLE_ROBOT, sec, 0xAA, max_payload=max_payload(7), config=CONFIG, peer_role=ROLE_OPERATOR),
            Envelope(ROLE_OPERATOR, sec, 0xCC, max_payload=max_payload(7), config=CONFIG))


@pytest.mark.parametrize("sec", MODES, ids=lambda s: s.mode)
def test_a_robot_with_an_operator_peer_opens_the_operators_frames(sec: Security) -> None:
    robot, operator = _teleop_pair(sec)
    assert robot.peer_role == ROLE_OPERATOR and operator.peer_role == ROLE_ROBOT  # an operator's default peer
    data = operator.seal(OP_PAYLOAD, seq=3, peer=0xAA)
    assert data[1] & 0x03 == ROLE_OPERATOR
    assert robot.open(data) == Frame(0xCC, 0xAA, 3, OP_PAYLOAD, CONFIG)
    back = robot.seal(SLAVE_PAYLOAD, seq=4, peer=0xCC)
    assert operator.open(back) == Frame(0xAA, 0xCC, 4, SLAVE_PAYLOAD, CONFIG)


@pytest.mark.parametrize("sec", MODES, ids=lambda s: s.mode)
def test_a_robot_with_an_operator_peer_refuses_a_cloud_as_wrong_role(sec: Security) -> None:
    robot, operator = _teleop_pair(sec)
    cloud = Envelope(ROLE_CLOUD, sec, 0xBB, max_payload=max_payload(7), config=CONFIG)
    assert robot.open(cloud.seal(PAYLOAD, seq=1, peer=0xAA)) == "wrong_role"
    assert robot.open(robot.seal(SLAVE_PAYLOAD, seq=1, peer=0xCC)) == "wrong_role"  # reflected back to it
    # and the other way: a cloud topology's robot refuses the operator, the operator refuses the cloud
    plain_robot = Envelope(ROLE_ROBOT, sec, 0xAD, max_payload=max_payload(7), config=CONFIG)
    assert plain_robot.peer_role == ROLE_CLOUD
    assert plain_robot.open(operator.seal(OP_PAYLOAD, seq=1, peer=0xAD)) == "wrong_role"
    assert operator.open(cloud.seal(PAYLOAD, seq=1, peer=0xCC)) == "wrong_role"


def test_a_frame_relabelled_as_an_operators_is_forged() -> None:
    # the role is authenticated and keys the sender's session: a cloud's frame with its role bits set to
    # the operator's passes the role check but not the MAC
    sec = MODES[0]
    robot, _ = _teleop_pair(sec)
    cloud = Envelope(ROLE_CLOUD, sec, 0xCC, max_payload=max_payload(7), config=CONFIG)
    frame = bytearray(cloud.seal(OP_PAYLOAD, seq=1, peer=0xAA))
    frame[1] = (frame[1] & ~0x03) | ROLE_OPERATOR
    assert robot.open(bytes(frame)) == "forged"


@pytest.mark.parametrize("role, peer_role", [
    (ROLE_ROBOT, ROLE_ROBOT), (ROLE_CLOUD, ROLE_CLOUD), (ROLE_OPERATOR, ROLE_OPERATOR),
    (ROLE_ROBOT, 0), (ROLE_ROBOT, 4), (0, ROLE_ROBOT), (4, None),
])
def test_a_role_and_peer_role_that_are_not_two_roles_raise(role, peer_role) -> None:
    with pytest.raises(LocalError, match="role and peer_role must be two of"):
        Envelope(role, MODES[0], 0xAA, max_payload=max_payload(7), config=CONFIG, peer_role=peer_role)
