"""Loopback integration of the real runtime: robot, cloud and shim as OS processes over UDP.

Marked ``realtime``: sockets and the wall clock. Timing on a shared 2-core box is noisy, so the
assertions are the issue's: success rate, no run of 20 missed cycles, stability, passivity.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest

from nodes import FR3, machine_stall_ms, scheduling_stall, start_node, summary, tdpa

pytestmark = pytest.mark.realtime


def _loop_kept_up(robot: dict, cloud: dict) -> bool:
    return (robot["command_success_rate"]["overall"] >= 0.99 and robot["loop"]["max_consecutive_missed"] < 20
            and cloud["loop"]["max_consecutive_missed"] < 20)


def _run(tmp_path: Path, free_base, *extra: str, duration: float = 5.0) -> tuple[dict, dict, dict]:
    """One ``tdpa run``; run again, once, if the loops fell behind during a scheduling stall."""
    for attempt in range(2):
        out = tmp_path / f"run{attempt}"
        res = subprocess.run(tdpa("run", "fr3-circle", "--duration", str(duration), "--base-port", str(free_base()),
                                   "--out", str(out), *FR3, *extra), capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        robot, cloud = summary(out / "robot"), summary(out / "cloud")
        stalled = scheduling_stall(robot, cloud) or any(machine_stall_ms(out).values())
        if _loop_kept_up(robot, cloud) or not stalled:
            break
    return summary(out), robot, cloud


def test_no_shim_summaries_agree_and_the_loop_keeps_up(tmp_path, free_base) -> None:
    run, robot, cloud = _run(tmp_path, free_base)
    assert robot["cycles"] == 5000 and robot["ended"] == "duration"
    rp, cp = robot["packets"], cloud["packets"]
    # what one sent, the other received (loopback drops nothing; the tail may be cut by the stop)
    assert cp["received"] <= rp["sent"] and rp["sent"] - cp["received"] < 50
    assert rp["received"] <= cp["sent"] and cp["sent"] - rp["received"] < 50
    assert rp["malformed"] == cp["malformed"] == 0
    assert robot["command_success_rate"]["overall"] >= 0.99
    assert robot["loop"]["max_consecutive_missed"] < 20 and cloud["loop"]["max_consecutive_missed"] < 20
    assert robot["stable"] and robot["passivity_ok"] and cloud["passivity_ok"]
    assert robot["safe_mode"]["entered"] == 0
    assert run["merged"] and run["passivity_ok"] and run["final_error_m"] < 0.1
    assert robot["tracking"]["mse_m2"] == run["mse_m2"] and robot["tracking"]["passivity_ok"]
    assert 0.0 < robot["rtt_ms"]["p50"] < 5.0


def test_with_the_shim_at_20ms_and_3_percent_loss(tmp_path, free_base) -> None:
    run, robot, cloud = _run(tmp_path, free_base, "--netem", "delay 10ms 1ms loss 3%")
    netem = summary(Path(run["out"]) / "netem")
    assert robot["stable"] and robot["passivity_ok"] and cloud["passivity_ok"] and run["passivity_ok"]
    assert 18.0 < robot["rtt_ms"]["p50"] < 26.0
    for d in ("up", "down"):
        assert 0.01 < netem[d]["dropped"] / netem[d]["in"] < 0.06
        assert 9.0 < netem[d]["delay_ms"]["p50"] < 12.0
    assert robot["packets"]["lost_est"] > 50


def test_start_order_cloud_one_second_after_the_robot(tmp_path, free_base, key_file) -> None:
    base = free_base()
    robot = start_node("robot", base, tmp_path / "robot", 6.0, key_file)
    time.sleep(1.0 + 1.5)  # 1.5 s: the robot's own start-up (model loading) before its loop runs
    cloud = start_node("cloud", base, tmp_path / "cloud", 6.0, key_file)
    assert robot.wait(timeout=60) == 0 and cloud.wait(timeout=60) == 0
    r = summary(tmp_path / "robot")
    assert r["session"]["established"] and r["session"]["start_cycle"] > 500  # waited, under local damping
    assert r["stable"] and r["passivity_ok"] and r["safe_mode"]["entered"] == 0


def test_sigterm_finishes_logs_and_summaries(tmp_path, free_base) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(tdpa("run", "fr3-circle", "--duration", "30", "--base-port", str(free_base()),
                                  "--out", str(out), *FR3), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5.0)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    run = summary(out)
    assert run["interrupted"] == "SIGTERM"
    for node in ("robot", "cloud"):
        s = summary(out / node)
        assert s["ended"] == "signal SIGTERM" and 0 < s["cycles"] < 30_000
        assert (out / node / "log.npz").is_file()
    assert "real run" in stdout


@pytest.mark.parametrize("flag", ["--encrypt", "--insecure"])
def test_encrypted_and_insecure_runs(flag: str, tmp_path, free_base) -> None:
    res = subprocess.run(tdpa("run", "planar-fig5", "--duration", "3", "--base-port", str(free_base()),
                              "--out", str(tmp_path), flag), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert ("not authenticated" in res.stderr) == (flag == "--insecure")
    for node in ("robot", "cloud"):
        s = summary(tmp_path / node)
        assert s["security"]["mode"] == flag.removeprefix("--")
        assert s["packets"]["hostile"] == 0 and s["packets"]["fresh"] > 2500 and s["passivity_ok"]


def test_wave_scheme_under_the_sharp_preset_through_the_shim(tmp_path, free_base) -> None:
    """The issue's real run: the wave scheme, 30 s, one way 1.5 s ± 1.1 s changing sharply, 3 % loss."""
    res = subprocess.run(tdpa("run", "fr3-circle", "--duration", "30", "--base-port", str(free_base()),
                              "--netem", "preset sharp-1500±1100ms loss 3%", "--out", str(tmp_path),
                              "--set", "tdpa.scheme=wave", *FR3), capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stderr
    run, robot, cloud = summary(tmp_path), summary(tmp_path / "robot"), summary(tmp_path / "cloud")
    assert robot["ended"] == "duration" and robot["cycles"] == 30_000 and cloud["ended"] == "duration"
    assert robot["stable"] and robot["passivity_ok"] and cloud["passivity_ok"]
    assert run["merged"] and run["passivity_ok"] and run["finite"]
    assert robot["session"]["established"] and robot["packets"]["hostile"] == 0
    assert robot["pc_active_steps"] + cloud["pc_active_steps"] > 0  # the wave PCs did act
