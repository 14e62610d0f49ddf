"""Codec: round trips, and hostile bytes that either decode or raise RemoteError, nothing else."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from common.wire.codec import (PROTOCOL_VERSION, CommandPacket, Decoder, StatePacket, encode)
from common.errors import RemoteError

N = 7
finite = st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e100, max_value=1e100)
vec = st.lists(finite, min_size=N, max_size=N).map(np.array)
u63 = st.integers(0, 2**63 - 1)
echo = st.integers(-1, 2**63 - 1)
energy = st.floats(min_value=0.0, max_value=1e12, allow_nan=False)
states = st.builds(StatePacket, u63, st.integers(-2**63, 2**63 - 1), echo, st.integers(-2**63, 2**63 - 1),
                   energy, vec, vec)
commands = st.builds(CommandPacket, u63, st.integers(-2**63, 2**63 - 1), echo, st.integers(-2**63, 2**63 - 1),
                     energy, vec)


def _same(a, b) -> bool:
    return type(a) is type(b) and all(
        np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b))


@given(st.one_of(states, commands))
def test_round_trip(packet) -> None:
    assert _same(Decoder(N).decode(encode(packet)), packet)


def _decode_or_remote_error(data: bytes) -> None:
    try:
        pkt = Decoder(N).decode(data)
    except RemoteError:
        return
    # whatever decodes is fully valid
    vectors = [pkt.dq, pkt.q] if isinstance(pkt, StatePacket) else [pkt.tau]
    assert all(v.shape == (N,) and np.isfinite(v).all() for v in vectors)
    assert pkt.seq >= 0 and math.isfinite(pkt.e_in) and pkt.e_in >= 0


@settings(max_examples=500)
@given(st.binary(max_size=300))
def test_random_bytes_never_raise_anything_else(data: bytes) -> None:
    _decode_or_remote_error(data)


@settings(max_examples=500)
@given(st.one_of(states, commands), st.data())
def test_mutated_packets_never_raise_anything_else(packet, data) -> None:
    raw = bytearray(encode(packet))
    how = data.draw(st.sampled_from(["flip", "truncate", "extend", "splice"]))
    if how == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= 1 << data.draw(st.integers(0, 7))
    elif how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif how == "extend":
        raw += data.draw(st.binary(min_size=1, max_size=64))
    else:
        i = data.draw(st.integers(0, len(raw)))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=16))
    _decode_or_remote_error(bytes(raw))


def _state_fields(**change):
    fields = [PROTOCOL_VERSION, 1, 5, 10, -1, -1, 0.5, np.zeros(N).tobytes(), np.zeros(N).tobytes()]
    names = ["version", "kind", "seq", "t_ns", "echo_seq", "echo_t_ns", "e_in", "dq", "q"]
    for k, v in change.items():
        fields[names.index(k)] = v
    return msgpack.packb(fields)


@pytest.mark.parametrize("change, message", [
    ({"version": 99}, "protocol version 99"),
    ({"version": True}, "protocol version"),
    ({"kind": 7}, "unknown packet kind 7"),
    ({"seq": -3}, "bad integer header"),
    ({"seq": 1.5}, "bad integer header"),
    ({"e_in": float("nan")}, "e_in"),
    ({"e_in": -1.0}, "e_in"),
    ({"e_in": 1}, "e_in"),
    ({"dq": np.zeros(N - 1).tobytes()}, "vector 0 must be 56 bytes"),
    ({"q": np.array([0, 0, 0, np.inf, 0, 0, 0]).tobytes()}, "a vector holds non-finite"),
    ({"q": [0.0] * N}, "vector 1 must be"),
])
def test_invalid_fields_name_the_problem(change, message) -> None:
    with pytest.raises(RemoteError, match=message):
        Decoder(N).decode(_state_fields(**change))


def test_wrong_length_and_non_array() -> None:
    with pytest.raises(RemoteError, match="fields, expected 9"):
        Decoder(N).decode(msgpack.packb([PROTOCOL_VERSION, 1, 0, 0, -1, -1, 0.0, b""]))
    with pytest.raises(RemoteError, match="not a msgpack array"):
        Decoder(N).decode(msgpack.packb({"v": 1}))
    with pytest.raises(RemoteError, match="undecodable"):
        Decoder(N).decode(b"\xc1")


# --- the tele-operation kinds: OperatorPacket (kind 3) and SlavePacket (kind 4) ---

from common.wire.codec import (KIND_OPERATOR, KIND_SLAVE, REPLAY_STATES, OperatorPacket, SlavePacket,  # noqa: E402
                               max_payload)

t64 = st.integers(-2**63, 2**63 - 1)
mode_code = st.integers(0, 1)
operators = st.builds(OperatorPacket, u63, t64, echo, t64, energy, mode_code, u63, vec, vec)
slaves = st.builds(SlavePacket, u63, t64, echo, t64, energy, mode_code, u63,
                   st.integers(0, len(REPLAY_STATES) - 1), vec, vec)
BIG = 2**63 - 1


@given(st.one_of(operators, slaves))
def test_teleop_packets_round_trip(packet) -> None:
    out = Decoder(N).decode(encode(packet))
    assert _same(out, packet)
    assert all(type(x) is int for x in out[5:-2])  # the mode fields come back as ints, not floats
    assert out[-2].shape == (N,) and out[-1].shape == (N,)


def test_teleop_packets_keep_their_kind_and_vector_order() -> None:
    u, q = np.arange(1.0, N + 1), -np.arange(1.0, N + 1)
    op = Decoder(N).decode(encode(OperatorPacket(3, 4, 2, 1, 0.25, 1, 9, u, q)))
    sl = Decoder(N).decode(encode(SlavePacket(3, 4, 2, 1, 0.25, 0, 9, 2, u, q)))
    assert msgpack.unpackb(encode(OperatorPacket(3, 4, 2, 1, 0.25, 1, 9, u, q)))[1] == KIND_OPERATOR
    assert msgpack.unpackb(encode(SlavePacket(3, 4, 2, 1, 0.25, 0, 9, 2, u, q)))[1] == KIND_SLAVE
    assert type(op) is OperatorPacket and (op.mode_req, op.epoch) == (1, 9)
    assert np.array_equal(op.u, u) and np.array_equal(op.q_m, q)
    assert type(sl) is SlavePacket and (sl.mode_active, sl.ack_epoch, sl.replay) == (0, 9, 2)
    assert REPLAY_STATES[sl.replay] == "replay"
    assert np.array_equal(sl.v, u) and np.array_equal(sl.q_s, q)


def _teleop_fields(kind: int, **change):
    """A valid kind-3 or kind-4 packet as its msgpack field list, with fields changed by name."""
    names = ["version", "kind", "seq", "t_ns", "echo_seq", "echo_t_ns", "e_in"]
    fields = [PROTOCOL_VERSION, kind, 5, 10, -1, -1, 0.5]
    if kind == KIND_OPERATOR:
        names += ["mode_req", "epoch", "u", "q_m"]
        fields += [0, 3]
    else:
        names += ["mode_active", "ack_epoch", "replay", "v", "q_s"]
        fields += [1, 3, 2]
    fields += [np.zeros(N).tobytes(), np.ones(N).tobytes()]
    for k, v in change.items():
        fields[names.index(k)] = v
    return fields


def test_the_valid_teleop_field_lists_decode() -> None:
    # the base of the rejection cases below: unchanged, each decodes
    assert type(Decoder(N).decode(msgpack.packb(_teleop_fields(KIND_OPERATOR)))) is OperatorPacket
    assert type(Decoder(N).decode(msgpack.packb(_teleop_fields(KIND_SLAVE)))) is SlavePacket
    assert Decoder(N).decode(msgpack.packb(_teleop_fields(KIND_SLAVE, replay=len(REPLAY_STATES) - 1))).replay == 3


@pytest.mark.parametrize("kind, change", [
    (KIND_OPERATOR, {"mode_req": 2}),
    (KIND_OPERATOR, {"mode_req": -1}),
    (KIND_OPERATOR, {"epoch": -1}),
    (KIND_OPERATOR, {"mode_req": True}),
    (KIND_OPERATOR, {"epoch": False}),
    (KIND_OPERATOR, {"epoch": 1.0}),
    (KIND_OPERATOR, {"mode_req": None}),
    (KIND_SLAVE, {"mode_active": 2}),
    (KIND_SLAVE, {"ack_epoch": -1}),
    (KIND_SLAVE, {"replay": len(REPLAY_STATES)}),
    (KIND_SLAVE, {"replay": -1}),
    (KIND_SLAVE, {"replay": True}),
    (KIND_SLAVE, {"mode_active": True}),
    (KIND_SLAVE, {"ack_epoch": "3"}),
], ids=lambda v: repr(v))
def test_bad_mode_fields_are_remote_errors(kind, change) -> None:
    with pytest.raises(RemoteError, match=f"bad mode fields of packet kind {kind}"):
        Decoder(N).decode(msgpack.packb(_teleop_fields(kind, **change)))


@pytest.mark.parametrize("kind, change, message", [
    (KIND_OPERATOR, {"seq": True}, "bad integer header"),
    (KIND_SLAVE, {"echo_seq": -2}, "bad integer header"),
    (KIND_OPERATOR, {"e_in": float("inf")}, "e_in"),
    (KIND_OPERATOR, {"u": np.zeros(N - 1).tobytes()}, "vector 0 must be 56 bytes"),
    (KIND_SLAVE, {"q_s": np.full(N, np.nan).tobytes()}, "non-finite"),
    (KIND_SLAVE, {"v": [0.0] * N}, "vector 0 must be"),
])
def test_bad_teleop_header_and_vectors_are_remote_errors(kind, change, message) -> None:
    with pytest.raises(RemoteError, match=message):
        Decoder(N).decode(msgpack.packb(_teleop_fields(kind, **change)))


@pytest.mark.parametrize("kind, expected", [(KIND_OPERATOR, 11), (KIND_SLAVE, 12)])
def test_teleop_packets_with_the_wrong_field_count(kind, expected) -> None:
    fields = _teleop_fields(kind)
    for wrong in (fields[:-1], fields + [np.zeros(N).tobytes()], fields[:9]):
        with pytest.raises(RemoteError, match=f"packet kind {kind} has {len(wrong)} fields, expected {expected}"):
            Decoder(N).decode(msgpack.packb(wrong))
    # a state packet's fields under a tele-operation kind
    state = msgpack.unpackb(encode(StatePacket(1, 2, -1, -1, 0.0, np.zeros(N), np.zeros(N))))
    state[1] = kind
    with pytest.raises(RemoteError, match=f"expected {expected}"):
        Decoder(N).decode(msgpack.packb(state))


def test_max_payload_bounds_the_teleop_kinds_at_their_largest() -> None:
    n = 7
    big = np.full(n, -1.7976931348623157e308)
    largest = [
        OperatorPacket(BIG, -2**63, BIG, -2**63, 1.7976931348623157e308, 1, BIG, big, big),
        OperatorPacket(BIG, BIG, BIG, BIG, 1e300, 1, BIG, big, big),
        SlavePacket(BIG, -2**63, BIG, -2**63, 1.7976931348623157e308, 1, BIG, len(REPLAY_STATES) - 1, big, big),
        SlavePacket(BIG, BIG, BIG, BIG, 1e300, 1, BIG, 3, big, big),
    ]
    for packet in largest:
        data = encode(packet)
        assert len(data) <= max_payload(n), (type(packet).__name__, len(data), max_payload(n))
        assert _same(Decoder(n).decode(data), packet)  # the largest are valid, not refused


@settings(max_examples=200)
@given(st.one_of(operators, slaves, states, commands))
def test_max_payload_bounds_every_kind(packet) -> None:
    assert len(encode(packet)) <= max_payload(N)


def _decode_teleop_or_remote_error(data: bytes) -> None:
    try:
        pkt = Decoder(N).decode(data)
    except RemoteError:
        return
    vectors = [v for v in pkt if isinstance(v, np.ndarray)]
    assert vectors and all(v.shape == (N,) and np.isfinite(v).all() for v in vectors)
    assert pkt.seq >= 0 and math.isfinite(pkt.e_in) and pkt.e_in >= 0
    if isinstance(pkt, (OperatorPacket, SlavePacket)):
        assert pkt[5] in (0, 1) and pkt[6] >= 0
    if isinstance(pkt, SlavePacket):
        assert 0 <= pkt.replay < len(REPLAY_STATES)


@settings(max_examples=200)
@given(st.one_of(operators, slaves), st.data())
def test_mutated_teleop_packets_never_raise_anything_else(packet, data) -> None:
    raw = bytearray(encode(packet))
    for _ in range(data.draw(st.integers(1, 8))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= 1 << data.draw(st.integers(0, 7))
    _decode_teleop_or_remote_error(bytes(raw))
