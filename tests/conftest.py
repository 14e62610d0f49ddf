"""Shared fixtures: scenarios built from the bundled presets, and a click runner."""

from __future__ import annotations

import socket
import time

import pytest
from click.testing import CliRunner

from common.config.scenario import Scenario
from common.config.load import load_scenario


@pytest.fixture
def planar() -> Scenario:
    return load_scenario("planar-fig5")


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


def find_free_base() -> int:
    """A base port P with P..P+4 free on loopback (checked by binding)."""
    for base in range(41000 + (int(time.time() * 1000) % 97) * 40, 65000, 40):
        socks = []
        try:
            for p in range(base, base + 5):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free UDP ports")


@pytest.fixture
def key_file(tmp_path):
    """A fresh pre-shared key file, as `tdpa keygen` writes it."""
    from common.wire.keyfile import generate_key, write_key

    return write_key(tmp_path / "test.key", generate_key())


@pytest.fixture
def free_base():
    """A function returning a fresh free base port P (P..P+4 free)."""
    return find_free_base
