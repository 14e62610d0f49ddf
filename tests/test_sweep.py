"""tdpa sweep and tdpa plot on tiny runs: rows, files, parallel workers, figures."""

from __future__ import annotations

import csv
import json

import pytest

from common.config.load import load_scenario
from common.errors import ConfigError
from common.runtime.runlog import load
from tdpa.cli import main
from tdpa.sweep import COLUMNS, RunSpec, network_overrides, preset_overrides, run_one

SHORT = ["--set", "scenario.duration_s=0.6", "--set", "scenario.evaluation_start_s=0.1"]


def test_network_overrides_split_the_rtt_and_keep_the_relative_jitter() -> None:
    got = network_overrides("fr3-circle", 100.0)
    assert "netem.up.delay_ms=50.0" in got and "netem.down.delay_ms=50.0" in got
    assert "netem.up.jitter_ms=2.5" in got and "netem.down.jitter_ms=2.5" in got  # 5 % of 50 ms
    assert "netem.up.jitter_ms=0.0" in network_overrides("planar-fig5", 100.0)


def test_preset_overrides_put_the_spec_in_place_of_the_links_fields() -> None:
    got = preset_overrides("fr3-circle", "100±50ms")  # fr3-circle's links are fields: delay, jitter, loss, order
    for d in ("up", "down"):
        link = getattr(load_scenario("fr3-circle", overrides=got).netem, d)
        assert link.spec == "preset 100±50ms loss 3%" and link.given_fields() == ()
    with pytest.raises(ConfigError, match="planar-sharp: an RTT sets the links' delay_ms, but they are tc-netem"):
        network_overrides("planar-sharp", 100.0)


def test_run_one_applies_rtt_variant_and_seed() -> None:
    row = run_one(RunSpec("planar-fig5", 40.0, "baseline", 2, ("scenario.duration_s=0.3",)))
    assert set(row) == set(COLUMNS)
    assert (row["rtt_ms"], row["variant"], row["seed"], row["scheme"]) == (40.0, "baseline", 2, "energy")
    assert row["sim_time_s"] == pytest.approx(0.3)


def test_sweep_writes_rows_plot_and_table(runner, tmp_path) -> None:
    res = runner.invoke(main, ["sweep", "fr3-circle", "--rtt-ms", "0,160", "--variants", "baseline,modified",
                               "--seeds", "2", "--jobs", "2", "--keep-logs", "--out", str(tmp_path), *SHORT])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows) == 8 and set(rows[0]) == set(COLUMNS)
    assert [(r["rtt_ms"], r["variant"], r["seed"]) for r in rows[:4]] == [
        ("0.0", "baseline", "0"), ("0.0", "baseline", "1"), ("0.0", "modified", "0"), ("0.0", "modified", "1")]
    meta = json.loads((tmp_path / "sweep.json").read_text())
    assert meta["seeds"] == 2 and len(meta["rows"]) == 8
    assert all(r["passivity_ok"] for r in meta["rows"])
    assert (tmp_path / "mse_vs_rtt.png").stat().st_size > 10_000
    assert len(load(tmp_path / "runs" / "rtt160-modified-seed1")["t"]) > 0
    assert "RTT [ms]" in res.output and "baseline" in res.output
    # the kept run folders feed tdpa plot
    res = runner.invoke(main, ["plot", str(tmp_path / "runs" / "rtt160-baseline-seed0"),
                               str(tmp_path / "runs" / "rtt160-modified-seed0"), "--out", str(tmp_path / "f8.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "f8.png").stat().st_size > 10_000


def test_sweep_and_plot_reject_bad_input(runner, tmp_path) -> None:
    res = runner.invoke(main, ["sweep", "fr3-circle", "--rtt-ms", "0,abc"])
    assert res.exit_code == 2 and "comma-separated list of numbers" in res.output
    res = runner.invoke(main, ["sweep", "fr3-circle", "--rtt-ms", "0", "--set", "tdpa.nope=1"])
    assert res.exit_code == 2 and "unknown key 'tdpa.nope'" in res.output
    res = runner.invoke(main, ["plot", str(tmp_path)])
    assert res.exit_code == 2 and "not a run folder" in res.output and "Traceback" not in res.output


def test_a_teleop_sweep_runs_each_baseline_on_the_same_seeds_and_tables_them(runner, tmp_path) -> None:
    short = ["--set", "scenario.duration_s=4.5", "--set", 'teleop.switch=[{t = 3.2, mode = "autonomous"}]']
    res = runner.invoke(main, ["sweep", "planar-teleop", "--presets", "100±50ms", "--variants", "modified",
                               "--baselines", "nftsm,position-replay", "--jobs", "2", "--out", str(tmp_path), *short])
    assert res.exit_code == 0, res.output
    rows = json.loads((tmp_path / "sweep.json").read_text())["rows"]
    assert [(r["baseline"], r["seed"]) for r in rows] == [("nftsm", 0), ("position-replay", 0)]
    nftsm, replay = rows
    assert nftsm["funnel_violations"] is not None and replay["funnel_violations"] is None  # only the NFTSM has one
    assert nftsm["free_steps"] > 0 and nftsm["free_torque_tv_nm"] > 0.0
    table = (tmp_path / "baselines.md").read_text()
    assert "| nftsm | 1 | 1/1, 1/1 |" in table and "| position-replay | 1 | 1/1, 1/1 |" in table
    res = runner.invoke(main, ["sweep", "fr3-circle", "--rtt-ms", "0", "--baselines", "nftsm"])
    assert res.exit_code == 2 and "fr3-circle has no [teleop]" in res.output and "Traceback" not in res.output
    res = runner.invoke(main, ["sweep", "planar-teleop", "--rtt-ms", "0", "--baselines", "pd"])
    assert res.exit_code == 2 and "'pd' is not a baseline: one of nftsm, computed-torque" in res.output
