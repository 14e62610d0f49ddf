"""Faults of the real runtime, as they happen to processes: kill -9 of the cloud (and its restart), of
the robot and of the shim, and SIGINT to `tdpa run`. What only processes show: exit codes, the
launcher's marks, start-up summaries, streamed logs that lose at most their last chunk (100 cycles),
new sessions across real restarts. The rules in cycles (safe-mode latency, resync, energy reset,
idle) are tests/test_faults.py's, on virtual time; nothing here depends on the machine's timing.
"""

from __future__ import annotations

import os
import signal
import subprocess

import numpy as np
import pytest

from common.runtime.runlog import FLUSH_EVERY_ROWS, load
from nodes import FR3, start_node, summary, tdpa, wait_rows, wait_running

pytestmark = pytest.mark.realtime


def _start_run(tmp_path, base: int, duration: float, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(tdpa("run", "fr3-circle", "--duration", str(duration), "--base-port", str(base),
                                 "--out", str(tmp_path), *FR3, *extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _rows_lost(logged: np.ndarray, received: np.ndarray) -> int:
    """How many distinct values the peer received after the last row of a killed node's log: its cycles
    that ran but were not on disk (each cycle sends its row's value, exactly, in float64)."""
    hit = np.flatnonzero((received == logged[-1]).all(axis=1))
    assert hit.size, "the log's last row never reached the peer"
    after = received[hit[-1]:]
    return int(np.count_nonzero((np.diff(after, axis=0) != 0).any(axis=1)))


def _finish(proc: subprocess.Popen) -> str:
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    return out


def test_cloud_killed_then_restarted_with_the_same_key_resumes_in_a_new_session(tmp_path, free_base,
                                                                                 key_file) -> None:
    base = free_base()
    first = start_node("cloud", base, tmp_path / "cloud1", 60.0, key_file)
    wait_running(tmp_path / "cloud1")
    robot = start_node("robot", base, tmp_path / "robot", 60.0, key_file)
    wait_rows(tmp_path / "cloud1", 500)  # in session
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=10)
    second = start_node("cloud", base, tmp_path / "cloud2", 60.0, key_file)
    wait_rows(tmp_path / "cloud2", 500)  # the new session runs
    for proc in (robot, second):
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    r = summary(tmp_path / "robot")
    sm = r["safe_mode"]
    assert not sm["in_safe_mode_at_end"] and r["session"]["cloud_sessions"] == 2
    # the kill sent the robot to safe mode, and the new cloud's first command started a new session
    events = [e["event"] for e in sm["events"]]
    assert "enter" in events and events[events.index("new session") - 1] == "enter"
    assert r["stable"] and r["passivity_ok"] and r["packets"]["hostile"] == 0
    c2 = summary(tmp_path / "cloud2")
    assert c2["session"]["established"] and c2["passivity_ok"] and c2["ended"] == "signal SIGTERM"
    assert r["session"]["cloud_session_at_end"] == c2["security"]["session"]
    # the killed cloud left its last summary and its log, but for at most its last chunk
    c1 = summary(tmp_path / "cloud1")
    assert c1["ended"].startswith("no clean exit")
    log = load(tmp_path / "cloud1")
    assert np.isfinite(log["E2_in"]).all()
    switch = next(e["cycle"] for e in sm["events"] if e["event"] == "new session")
    assert _rows_lost(log["tau_c"], load(tmp_path / "robot")["tau_d"][:switch]) <= FLUSH_EVERY_ROWS


def test_robot_killed_the_cloud_idles_and_reports_it(tmp_path, free_base) -> None:
    proc = _start_run(tmp_path, free_base(), 4.0)
    pid = wait_running(tmp_path / "robot")
    wait_rows(tmp_path / "robot", 500)
    os.kill(pid, signal.SIGKILL)
    _finish(proc)
    run, r, c = summary(tmp_path), summary(tmp_path / "robot"), summary(tmp_path / "cloud")
    assert run["exit_codes"]["robot"] == -signal.SIGKILL and run["exit_codes"]["cloud"] == 0
    assert r["ended"].startswith("killed by SIGKILL")
    assert c["robot_link"]["lost"] == 1 and c["robot_link"]["idle_at_end"] and c["idle_cycles"] > 0
    assert c["ended"] == "duration" and c["passivity_ok"]
    log = load(tmp_path / "robot")  # the streamed log of the killed robot, but for at most its last chunk
    assert _rows_lost(log["q_r"], load(tmp_path / "cloud")["q_rd"]) <= FLUSH_EVERY_ROWS
    assert run["merged"] and run["passivity_ok"]  # the launcher merged it with the cloud's


def test_shim_killed_is_network_loss(tmp_path, free_base) -> None:
    proc = _start_run(tmp_path, free_base(), 4.0, "--netem", "delay 5ms")
    pid = wait_running(tmp_path / "netem")
    wait_rows(tmp_path / "robot", 500)
    os.kill(pid, signal.SIGKILL)
    _finish(proc)
    run, r, c, n = (summary(tmp_path / d) for d in ("", "robot", "cloud", "netem"))
    assert run["exit_codes"]["netem"] == -signal.SIGKILL and n["ended"].startswith("killed by SIGKILL")
    assert r["safe_mode"]["entered"] >= 1 and r["safe_mode"]["in_safe_mode_at_end"] and r["ended"] == "duration"
    assert c["robot_link"]["lost"] >= 1 and c["robot_link"]["idle_at_end"]
    assert r["session"]["cloud_sessions"] == c["session"]["robot_sessions"] == 1  # loss, not a restart
    assert r["stable"] and r["passivity_ok"] and c["passivity_ok"] and run["passivity_ok"]


def test_sigint_to_tdpa_run_completes_every_log(tmp_path, free_base) -> None:
    proc = _start_run(tmp_path, free_base(), 30.0, "--netem", "delay 5ms loss 1%")
    wait_rows(tmp_path / "robot", 500)
    proc.send_signal(signal.SIGINT)
    out = _finish(proc)
    assert summary(tmp_path)["interrupted"] == "SIGINT" and "real run" in out
    assert summary(tmp_path / "netem")["ended"] == "signal SIGTERM"
    for node, rows in (("robot", "cycles"), ("cloud", "session_cycles")):
        s = summary(tmp_path / node)
        assert s["ended"] == "signal SIGTERM"
        assert len(load(tmp_path / node)["t"]) == s[rows] == s["log"]["rows"] > 0  # every cycle on disk


def test_robot_killed_then_restarted_the_cloud_starts_a_new_session(tmp_path, free_base, key_file) -> None:
    base = free_base()
    cloud = start_node("cloud", base, tmp_path / "cloud", 60.0, key_file)
    wait_running(tmp_path / "cloud")
    first = start_node("robot", base, tmp_path / "robot1", 60.0, key_file)
    wait_rows(tmp_path / "cloud", 500)  # in session
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=10)
    second = start_node("robot", base, tmp_path / "robot2", 2.0, key_file)
    assert second.wait(timeout=60) == 0
    cloud.send_signal(signal.SIGTERM)
    assert cloud.wait(timeout=30) == 0
    c, r2 = summary(tmp_path / "cloud"), summary(tmp_path / "robot2")
    assert c["session"]["robot_sessions"] == 2 and c["robot_link"]["new_sessions"] == 1
    assert [e["event"] for e in c["robot_link"]["events"]][:3] == ["robot lost", "robot back", "new session"]
    assert c["session"]["robot_session_at_end"] == r2["security"]["session"] and c["passivity_ok"]
    assert r2["session"]["established"] and r2["session"]["cloud_sessions"] == 1
    assert r2["stable"] and r2["passivity_ok"]
