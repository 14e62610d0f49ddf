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
