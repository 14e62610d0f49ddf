"""tdpa.plots.teleop_figure on a tiny tele-operation run, and its refusal of a cloud-topology run."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.config.load import load_scenario
from common.errors import ConfigError
from tdpa.lockstep import simulate
from tdpa.plots import teleop_figure


def test_teleop_figure_draws_a_tele_operation_run(tmp_path: Path) -> None:
    sc = load_scenario("planar-teleop", overrides=["scenario.duration_s=1.5",
                                                   'teleop.switch=[{t = 0.5, mode = "autonomous"}]'])
    run = simulate(sc, out_dir=tmp_path / "run")
    assert (run.arrays["mode_s"] == 1).any()  # an autonomous span to shade
    out = teleop_figure([tmp_path / "run"], tmp_path / "f.png")
    assert out == tmp_path / "f.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_teleop_figure_refuses_a_cloud_run_and_a_folder_without_a_summary(tmp_path: Path) -> None:
    simulate(load_scenario("planar-fig5", overrides=["scenario.duration_s=0.2"]), out_dir=tmp_path / "cloud")
    with pytest.raises(ConfigError, match="not a tele-operation run"):
        teleop_figure([tmp_path / "cloud"], tmp_path / "f.png")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="not a run folder"):
        teleop_figure([tmp_path / "empty"], tmp_path / "f.png")
    assert not (tmp_path / "f.png").exists()
