"""Loopback integration of the real runtime: robot, cloud and shim as OS processes over UDP.

Marked ``realtime``: sockets and the wall clock. Timing on a shared 2-core box is noisy, so the
assertions are the issue's: success rate, no run of 20 missed cycles, stability, passivity.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.realtime

FR3 = ["--set", "scenario.evaluation_start_s=1.0"]


def _tdpa(*args: str) -> list[str]:
    return [sys.executable, "-m", "tdpa", *args]


def _summary(path: Path) -> dict:
    return json.loads((path / "summary.json").read_text())


def scheduling_stall(*nodes: dict) -> bool:
    """True if a node's loop stood still for more than 10 ms although no cycle's own work took 10 ms:
    the process was runnable at real-time priority and not scheduled (this box is a shared 2-vCPU VM)."""
    return any(n["loop"]["period_error_us"]["max"] > 10_000 and n["loop"]["compute_us"]["max"] < 10_000
               for n in nodes)


def _loop_kept_up(robot: dict, cloud: dict) -> bool:
    return (robot["command_success_rate"]["overall"] >= 0.99 and robot["loop"]["max_consecutive_missed"] < 20
            and cloud["loop"]["max_consecutive_missed"] < 20)


def _run(tmp_path: Path, free_base, *extra: str, duration: float = 5.0) -> tuple[dict, dict, dict]:
    """One ``tdpa run``; run again, once, if the loops fell behind during a scheduling stall."""
    for attempt in range(2):
        out = tmp_path / f"run{attempt}"
        res = subprocess.run(_tdpa("run", "fr3-circle", "--duration", str(duration), "--base-port", str(free_base()),
                                   "--out", str(out), *FR3, *extra), capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        robot, cloud = _summary(out / "robot"), _summary(out / "cloud")
        if _loop_kept_up(robot, cloud) or not scheduling_stall(robot, cloud):
            break
    return _summary(out), robot, cloud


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
    netem = _summary(Path(run["out"]) / "netem")
    assert robot["stable"] and robot["passivity_ok"] and cloud["passivity_ok"] and run["passivity_ok"]
    assert 18.0 < robot["rtt_ms"]["p50"] < 26.0
    for d in ("up", "down"):
        assert 0.01 < netem[d]["dropped"] / netem[d]["in"] < 0.06
        assert 9.0 < netem[d]["delay_ms"]["p50"] < 12.0
    assert robot["packets"]["lost_est"] > 50


def _node(kind: str, base: int, out: Path, duration: float, key: Path) -> subprocess.Popen:
    me, peer = (base, base + 1) if kind == "robot" else (base + 1, base)
    return subprocess.Popen(_tdpa(kind, "fr3-circle", "--bind", f"127.0.0.1:{me}", "--peer", f"127.0.0.1:{peer}",
                                  "--duration", str(duration), "--out", str(out / kind), "--key-file", str(key),
                                  *FR3),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def test_start_order_cloud_one_second_after_the_robot(tmp_path, free_base, key_file) -> None:
    base = free_base()
    robot = _node("robot", base, tmp_path, 6.0, key_file)
    time.sleep(1.0 + 1.5)  # 1.5 s: the robot's own start-up (model loading) before its loop runs
    cloud = _node("cloud", base, tmp_path, 6.0, key_file)
    assert robot.wait(timeout=60) == 0 and cloud.wait(timeout=60) == 0
    r = _summary(tmp_path / "robot")
    assert r["session"]["established"] and r["session"]["start_cycle"] > 500  # waited, under local damping
    assert r["stable"] and r["passivity_ok"] and r["safe_mode"]["entered"] == 0


def test_cloud_killed_mid_run_robot_enters_safe_mode(tmp_path, free_base, key_file) -> None:
    base = free_base()
    cloud = _node("cloud", base, tmp_path, 30.0, key_file)
    robot = _node("robot", base, tmp_path, 6.0, key_file)
    time.sleep(1.5 + 2.5)  # start-up, then 2.5 s of control
    cloud.send_signal(signal.SIGKILL)
    cloud.wait(timeout=10)
    assert robot.wait(timeout=60) == 0
    r = _summary(tmp_path / "robot")
    sm = r["safe_mode"]
    assert sm["entered"] == 1 and sm["in_safe_mode_at_end"] and sm["max_latency_cycles"] <= 20
    assert sm["events"][0]["event"] == "enter" and r["session"]["established"]
    assert r["stable"] and r["passivity_ok"]
    assert r["command_success_rate"]["worst_window"] == 0.0  # the fault shows in the success windows


def test_sigterm_finishes_logs_and_summaries(tmp_path, free_base) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(_tdpa("run", "fr3-circle", "--duration", "30", "--base-port", str(free_base()),
                                  "--out", str(out), *FR3), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5.0)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    run = _summary(out)
    assert run["interrupted"] == "SIGTERM"
    for node in ("robot", "cloud"):
        s = _summary(out / node)
        assert s["ended"] == "signal SIGTERM" and 0 < s["cycles"] < 30_000
        assert (out / node / "log.npz").is_file()
    assert "real run" in stdout
