"""The tdpa CLI: files written, one line printed, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import socket

from common.runtime.runlog import rows_of
from tdpa.cli import main


def test_sim_writes_summary_and_prints_one_line(runner, tmp_path) -> None:
    res = runner.invoke(main, ["sim", "planar-fig5", "--variant", "modified", "--set", "scenario.duration_s=0.5",
                               "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert len(res.output.strip().splitlines()) == 1 and "planar-fig5 [modified]" in res.output
    assert json.loads((tmp_path / "summary.json").read_text())["steps"] == 500
    assert rows_of(tmp_path) == 500  # the log, on disk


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


def test_bad_inputs_give_one_line_and_exit_2(runner, tmp_path, key_file) -> None:
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[tdpa.energy]\neta = 'x'\n")
    broken_toml = tmp_path / "broken.toml"
    broken_toml.write_text("[tdpa\n")
    open_key = tmp_path / "open.key"
    open_key.write_text(key_file.read_text())
    open_key.chmod(0o644)
    junk_key = tmp_path / "junk.key"
    junk_key.write_text("hello")
    junk_key.chmod(0o600)
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    node = ["robot", "planar-fig5", "--duration", "1", "--out", str(tmp_path / "r"), "--no-rt"]
    addrs = ["--bind", "127.0.0.1:47990", "--peer", "127.0.0.1:47991"]
    for args, message in [
        (["sim", "planar-fig5", "--set", "tdpa.etaa=1"], "did you mean 'tdpa.energy.eta'"),
        (["sim", "planar-fig5", "--set", "tdpa.k_pos=-1"], "not Schur"),
        (["sim", "nope"], "no scenario file or preset 'nope'"),
        (["sim", str(bad_toml)], "tdpa.energy.eta = 'x' must be a number"),
        (["sim", str(broken_toml)], "broken.toml"),
        (["sim", str(tmp_path / "missing.toml")], "does not exist"),
        (["sim", "planar-fig5", "--bogus"], "No such option"),
        (["sim", "planar-fig5", "--out", "/proc/no/such/dir"], "/proc/no"),
        (["sweep", "planar-fig5", "--rtt-ms", "a,b"], "comma-separated list of numbers"),
        ([*node, *addrs], "--key-file"),
        ([*node, *addrs, "--key-file", str(open_key)], "chmod 600"),
        ([*node, *addrs, "--key-file", str(junk_key)], "64 hex digits"),
        ([*node, *addrs, "--key-file", str(tmp_path / "none.key")], "cannot read key file"),
        ([*node, *addrs, "--insecure", "--encrypt"], "exclude each other"),
        ([*node, "--bind", "localhost", "--peer", "127.0.0.1:1", "--key-file", str(key_file)], "--bind 'localhost'"),
        ([*node, "--bind", "127.0.0.1:70000", "--peer", "127.0.0.1:1", "--key-file", str(key_file)], "1..65535"),
        ([*node, "--bind", f"127.0.0.1:{busy.getsockname()[1]}", "--peer", "127.0.0.1:1", "--key-file",
          str(key_file)], "cannot bind"),
        (["run", "planar-fig5", "--netem", "delay soon"], "soon"),
        (["run", "planar-fig5", "--key-file", str(open_key)], "chmod 600"),
        (["run", "planar-fig5", "--duration", "1", "--base-port", str(busy.getsockname()[1] - 1), "--out",
          str(tmp_path / "busy")], "cloud failed to start (exit code 2): error: cannot bind"),
        (["keygen", str(key_file)], "exists"),
        (["netem", "--robot-listen", "127.0.0.1:1"], "missing --to-cloud"),
        (["netem", "set", "--control", "127.0.0.1:1", "--up", "loss lots"], "lots"),
    ]:
        res = runner.invoke(main, args)
        assert res.exit_code == 2, (args, res.output)
        assert message in res.output and "Traceback" not in res.output, (args, res.output)
        assert len(res.output.strip().splitlines()) == 1, (args, res.output)
    busy.close()


def test_bad_variant_is_a_usage_error(runner) -> None:
    res = runner.invoke(main, ["sim", "planar-fig5", "--variant", "modifed"])
    assert res.exit_code == 2 and "is not one of no-tdpa, baseline, modified" in res.output


def test_presets_lists_the_bundled_scenarios(runner) -> None:
    res = runner.invoke(main, ["presets"])
    names = [line.split()[0] for line in res.output.splitlines()]
    assert res.exit_code == 0 and names == ["fr3-circle", "fr3-excite", "fr3-teleop", "master-excite", "planar-excite",
                                           "planar-fig5", "planar-sharp", "planar-teleop", "planar-teleop-sharp",
                                           "planar-teleop-wall"]
