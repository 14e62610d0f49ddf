"""The error taxonomy: impossible arguments are LocalErrors, the machine's failures EnvironmentFailures."""

from __future__ import annotations

import socket

import pytest

from common.wire.codec import Decoder
from common.wire.envelope import ROLE_ROBOT, Envelope, Security
from common.errors import ConfigError, EnvironmentFailure, LocalError, RemoteError, TdpaError
from common.wire.keyfile import write_key
from common.wire.replay_window import ReplayWindow
from common.runtime.recorder import LogOptions, Recorder
from common.wire.shared_config import DIGEST_BYTES
from netem.proxy import UdpShim

SEC = Security("mac", bytes(range(32)))


def test_the_four_kinds_are_tdpa_errors_and_nothing_else() -> None:
    for kind in (RemoteError, LocalError, ConfigError, EnvironmentFailure):
        assert issubclass(kind, TdpaError) and not issubclass(kind, (OSError, ValueError))


@pytest.mark.parametrize("make, message", [
    (lambda tmp: Decoder(0), "n_dof"),
    (lambda tmp: Envelope(9, SEC, 1, max_payload=100, config=bytes(DIGEST_BYTES)), "role"),
    (lambda tmp: Envelope(ROLE_ROBOT, SEC, 0, max_payload=100, config=bytes(DIGEST_BYTES)), "session id"),
    (lambda tmp: ReplayWindow(0), "size"),
    (lambda tmp: Recorder(2, folder=tmp, options=LogOptions(chunk_rows=0)), "chunk_rows"),
    (lambda tmp: write_key(tmp / "k.key", b"short"), "32 bytes"),
    (lambda tmp: Security("bogus", bytes(32)), "security mode 'bogus'"),
    (lambda tmp: Security("mac"), "needs a 32-byte key"),
])
def test_impossible_arguments_are_a_local_error(tmp_path, make, message) -> None:
    with pytest.raises(LocalError, match=message):
        make(tmp_path)


def test_a_port_in_use_is_an_environment_failure() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        with pytest.raises(EnvironmentFailure, match="cannot bind"):
            UdpShim._bind(busy.getsockname())
