"""The tdpa CLI: files written, one line printed, and one-line errors with exit code 2."""

from __future__ import annotations

import json

from tdpa.cli import main


def test_sim_writes_summary_and_prints_one_line(runner, tmp_path) -> None:
    res = runner.invoke(main, ["sim", "planar-fig5", "--variant", "modified", "--set", "scenario.duration_s=0.5",
                               "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert len(res.output.strip().splitlines()) == 1 and "planar-fig5 [modified]" in res.output
    assert json.loads((tmp_path / "summary.json").read_text())["steps"] == 500
    assert (tmp_path / "log.npz").is_file()


def test_sim_compares_variants_side_by_side(runner, tmp_path) -> None:
    res = runner.invoke(main, ["sim", "planar-fig5", "--variant", "baseline,no-tdpa", "--set",
                               "scenario.duration_s=0.5", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "baseline" in res.output and "no-tdpa" in res.output and "final error [mm]" in res.output
    assert (tmp_path / "baseline" / "summary.json").is_file() and (tmp_path / "no-tdpa" / "summary.json").is_file()


def test_diverging_run_exits_zero(runner, tmp_path) -> None:
    res = runner.invoke(main, ["sim", "planar-fig5", "--variant", "no-tdpa", "--out", str(tmp_path)])
    assert res.exit_code == 0 and "UNSTABLE" in res.output
    assert json.loads((tmp_path / "summary.json").read_text())["stable"] is False


def test_bad_inputs_give_one_line_and_exit_2(runner, tmp_path) -> None:
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[tdpa]\neta = 'x'\n")
    for args, message in [
        (["sim", "planar-fig5", "--set", "tdpa.etaa=1"], "did you mean 'tdpa.eta'"),
        (["sim", "planar-fig5", "--set", "tdpa.k_pos=-1"], "not Schur"),
        (["sim", "nope"], "no scenario file or preset 'nope'"),
        (["sim", str(bad_toml)], "tdpa.eta = 'x' must be a number"),
        (["sim", str(tmp_path / "missing.toml")], "does not exist"),
    ]:
        res = runner.invoke(main, args)
        assert res.exit_code == 2, (args, res.output)
        assert message in res.output and "Traceback" not in res.output
        assert len(res.output.strip().splitlines()) == 1


def test_bad_variant_is_a_usage_error(runner) -> None:
    res = runner.invoke(main, ["sim", "planar-fig5", "--variant", "modifed"])
    assert res.exit_code == 2 and "is not one of no-tdpa, baseline, modified" in res.output


def test_presets_lists_the_bundled_scenarios(runner) -> None:
    res = runner.invoke(main, ["presets"])
    names = [line.split()[0] for line in res.output.splitlines()]
    assert res.exit_code == 0 and names == ["fr3-circle", "planar-fig5", "planar-sharp"]
