"""Faults of the real runtime, each as it happens to processes: kill -9 of the cloud (and its restart),
of the robot and of the shim, and SIGINT to `tdpa run`. The robot must stay safe and passive, and no
log may lose more than its last second (the nodes flush every 0.1 s).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import numpy as np
import pytest

from common.runlog import load
from nodes import FR3, start_node, summary, tdpa, wait_running

pytestmark = pytest.mark.realtime


def _start_run(tmp_path, base: int, duration: float, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(tdpa("run", "fr3-circle", "--duration", str(duration), "--base-port", str(base),
                                 "--out", str(tmp_path), *FR3, *extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen) -> str:
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    return out


def test_cloud_killed_then_restarted_with_the_same_key_resumes_in_a_new_session(tmp_path, free_base,
                                                                                 key_file) -> None:
    base = free_base()
    first = start_node("cloud", base, tmp_path / "cloud1", 30.0, key_file)
    wait_running(tmp_path / "cloud1")
    robot = start_node("robot", base, tmp_path / "robot", 12.0, key_file)
    wait_running(tmp_path / "robot")
    time.sleep(3.0)  # control
    first.send_signal(signal.SIGKILL)
    killed_at = time.monotonic()
    first.wait(timeout=10)
    time.sleep(1.0)  # the robot waits in safe mode
    second = start_node("cloud", base, tmp_path / "cloud2", 30.0, key_file)
    assert robot.wait(timeout=60) == 0
    second.send_signal(signal.SIGTERM)
    assert second.wait(timeout=30) == 0
    r = summary(tmp_path / "robot")
    sm = r["safe_mode"]
    assert sm["entered"] >= 1 and sm["max_latency_cycles"] <= 20 and sm["exited"] >= 1
    assert not sm["in_safe_mode_at_end"]
    assert r["session"]["cloud_sessions"] == 2
    assert [e["event"] for e in sm["events"]][:3] == ["enter", "new session", "exit"]
    assert r["stable"] and r["passivity_ok"] and r["packets"]["hostile"] == 0
    c2 = summary(tmp_path / "cloud2")
    assert c2["session"]["established"] and c2["passivity_ok"] and c2["ended"] == "signal SIGTERM"
    assert r["session"]["cloud_session_at_end"] == c2["security"]["session"]
    # the killed cloud left its start-up summary and its streamed log, up to at most a second before
    c1 = summary(tmp_path / "cloud1")
    assert c1["ended"].startswith("no clean exit") and not (tmp_path / "cloud1" / "log.npz").exists()
    log = load(tmp_path / "cloud1")
    assert killed_at - log["t_clock"][-1] <= 0.3 and np.isfinite(log["E2_in"]).all()


def test_robot_killed_the_cloud_idles_and_reports_it(tmp_path, free_base) -> None:
    proc = _start_run(tmp_path, free_base(), 8.0)
    pid = wait_running(tmp_path / "robot")
    time.sleep(3.0)
    os.kill(pid, signal.SIGKILL)
    killed_at = time.monotonic()
    _finish(proc)
    run, r, c = summary(tmp_path), summary(tmp_path / "robot"), summary(tmp_path / "cloud")
    assert run["exit_codes"]["robot"] == -signal.SIGKILL and run["exit_codes"]["cloud"] == 0
    assert r["ended"].startswith("killed by SIGKILL")
    assert c["robot_link"]["lost"] == 1 and c["robot_link"]["idle_at_end"] and c["idle_cycles"] > 3000
    assert c["ended"] == "duration" and c["passivity_ok"]
    log = load(tmp_path / "robot")  # the streamed log of the killed robot
    assert 0.0 <= killed_at - log["t_clock"][-1] <= 0.3
    assert run["merged"] and run["passivity_ok"]  # the launcher merged it with the cloud's


def test_shim_killed_is_network_loss(tmp_path, free_base) -> None:
    proc = _start_run(tmp_path, free_base(), 7.0, "--netem", "delay 5ms")
    pid = wait_running(tmp_path / "netem")
    wait_running(tmp_path / "robot")
    time.sleep(3.0)
    os.kill(pid, signal.SIGKILL)
    _finish(proc)
    run, r, c, n = (summary(tmp_path / d) for d in ("", "robot", "cloud", "netem"))
    assert run["exit_codes"]["netem"] == -signal.SIGKILL and n["ended"].startswith("killed by SIGKILL")
    assert r["safe_mode"]["entered"] == 1 and r["safe_mode"]["max_latency_cycles"] <= 20
    assert r["safe_mode"]["in_safe_mode_at_end"] and r["ended"] == "duration"
    assert c["robot_link"]["lost"] == 1 and c["robot_link"]["idle_at_end"]
    assert r["stable"] and r["passivity_ok"] and c["passivity_ok"] and run["passivity_ok"]


def test_sigint_to_tdpa_run_completes_every_log(tmp_path, free_base) -> None:
    proc = _start_run(tmp_path, free_base(), 30.0, "--netem", "delay 5ms loss 1%")
    wait_running(tmp_path / "robot")
    time.sleep(3.0)
    proc.send_signal(signal.SIGINT)
    out = _finish(proc)
    assert summary(tmp_path)["interrupted"] == "SIGINT" and "real run" in out
    assert summary(tmp_path / "netem")["ended"] == "signal SIGTERM"
    for node, rows in (("robot", "cycles"), ("cloud", "session_cycles")):
        s = summary(tmp_path / node)
        assert s["ended"] == "signal SIGTERM"
        assert not (tmp_path / node / "log.part").exists()  # complete: log.npz replaced the stream
        with np.load(tmp_path / node / "log.npz") as log:
            assert len(log["t"]) == s[rows] > 2000


def test_robot_killed_then_restarted_the_cloud_starts_a_new_session(tmp_path, free_base, key_file) -> None:
    base = free_base()
    cloud = start_node("cloud", base, tmp_path / "cloud", 12.0, key_file)
    wait_running(tmp_path / "cloud")
    first = start_node("robot", base, tmp_path / "robot1", 30.0, key_file)
    wait_running(tmp_path / "robot1")
    time.sleep(2.0)
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=10)
    second = start_node("robot", base, tmp_path / "robot2", 4.0, key_file)
    assert second.wait(timeout=60) == 0
    cloud.send_signal(signal.SIGTERM)
    assert cloud.wait(timeout=30) == 0
    c, r2 = summary(tmp_path / "cloud"), summary(tmp_path / "robot2")
    assert c["session"]["robot_sessions"] == 2 and c["robot_link"]["new_sessions"] == 1
    assert [e["event"] for e in c["robot_link"]["events"]][:3] == ["robot lost", "robot back", "new session"]
    assert c["session"]["robot_session_at_end"] == r2["security"]["session"] and c["passivity_ok"]
    assert r2["session"]["established"] and r2["safe_mode"]["entered"] == 0
    assert r2["command_success_rate"]["overall"] > 0.95 and r2["stable"] and r2["passivity_ok"]
