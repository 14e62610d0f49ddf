"""What the two nodes of a session must agree on, carried in every frame as an 18-byte digest.

A robot running one channel scheme and a cloud running another would each read the other's packets
as their own: waves applied as torques (issue 13 measured joint 7 swinging through 1.37 rad while
both summaries said passive). So every frame carries the sender's :class:`SharedConfig` digest in its
authenticated header, and a receiver drops a frame whose digest differs from its own as
``config_mismatch``, before it decodes anything: the node stays waiting (or safe), applies no peer
value, and can name what differs.

Wire form, little-endian (18 bytes): scheme (the first 4 bytes of BLAKE2b of its name) | n_dof u16 |
ts [µs] u32 | model (4 bytes of BLAKE2b of the robot model's MJCF) | the scheme's own shared
parameters (4 bytes of BLAKE2b of their JSON, e.g. the wave impedance b, and in the tele-operation
topology its name and channel). The protocol version is
the frame's own first byte.
"""

from __future__ import annotations

import hashlib
import json
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from common.config.scenario import Scenario

_WIRE = struct.Struct("<4sHI4s4s")
DIGEST_BYTES = _WIRE.size  # 18


def _hash4(data: bytes) -> bytes:
    return hashlib.blake2b(data, digest_size=4).digest()


@dataclass(frozen=True)
class SharedConfig:
    """scheme: its name; n_dof: joints; ts_us [µs]: the control period; model: the robot model's
    MJCF bytes, hashed; params: the scheme's own shared parameters (name -> value), hashed."""

    scheme: str
    n_dof: int
    ts_us: int
    model: bytes
    params: bytes

    @classmethod
    def of(cls, scenario: "Scenario", n_dof: int) -> "SharedConfig":
        """From a scenario, for a robot of ``n_dof`` joints (the model both nodes load: robot.model)."""
        from common.channel import SCHEMES

        t = scenario.tdpa
        shared = SCHEMES[t.scheme].shared(t.own, n_dof)  # only the selected scheme's parameters
        if scenario.teleop.enabled:  # the topology: a cloud and a slave station refuse each other
            shared = {**shared, "topology": "teleop", "channel": scenario.teleop.channel}
        return cls(t.scheme, n_dof, int(round(scenario.scenario.ts_s * 1e6)),
                   _hash4(scenario.model_path().read_bytes()),
                   _hash4(json.dumps(shared, sort_keys=True).encode()))

    def digest(self) -> bytes:
        """The 18 bytes every frame carries."""
        return _WIRE.pack(_hash4(self.scheme.encode()), self.n_dof, self.ts_us, self.model, self.params)


def describe(own: bytes, peer: bytes, own_role: str, peer_role: str) -> str:
    """One line naming what differs between two digests, e.g. ``scheme: robot energy, cloud wave``."""
    from common.channel import SCHEMES

    if len(peer) != DIGEST_BYTES:
        return f"the {peer_role}'s configuration digest is not {DIGEST_BYTES} bytes"
    names = {_hash4(name.encode()): name for name in SCHEMES}
    a, b = _WIRE.unpack(own), _WIRE.unpack(peer)
    fields = (("scheme", lambda v: names.get(v, f"unknown ({v.hex()})")), ("n_dof", str),
              ("ts", lambda v: f"{v} us"), ("model", lambda v: v.hex()), ("scheme parameters", lambda v: v.hex()))
    parts = [f"{name}: {own_role} {show(x)}, {peer_role} {show(y)}" for (name, show), x, y in zip(fields, a, b)
             if x != y]
    return "; ".join(parts) or "no difference"
