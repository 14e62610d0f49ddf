"""Shared fixtures: scenarios built from the bundled presets, and a click runner."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from common.config import Scenario, load_scenario


@pytest.fixture
def planar() -> Scenario:
    return load_scenario("planar-fig5")


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()
