"""Runs of any length: a node's memory does not depend on its duration, every cycle reaches the disk
far past the recorder's window, and the summary is there to watch while the run goes on. The hour
itself is `tdpa bench soak`'s; here, counts and states of a few seconds."""

from __future__ import annotations

import resource
import signal
import subprocess
import time

import numpy as np
import pytest

from common.runtime.node_report import RUNNING
from common.runtime.runlog import load, rows_of
from nodes import summary, tdpa, wait_rows, wait_running
from tdpa.soak import rss_mb

pytestmark = pytest.mark.realtime


@pytest.mark.parametrize("duration", [["--duration", "3600"], []], ids=["an-hour", "no-duration"])
def test_a_long_run_starts_small_and_logs_every_cycle_past_its_window(duration: list[str], tmp_path, free_base,
                                                                       key_file) -> None:
    base, out = free_base(), tmp_path / "robot"
    # no cloud: the robot waits under local damping, and logs every cycle all the same
    proc = subprocess.Popen(tdpa("robot", "fr3-circle", "--bind", f"127.0.0.1:{base}", "--peer",
                                 f"127.0.0.1:{base + 1}", "--out", str(out), "--key-file", str(key_file),
                                 "--log-chunk-rows", "10", *duration),  # a window of 80 rows
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    pid = wait_running(out)
    wait_rows(out, 1500)
    resident = rss_mb(pid)
    deadline, live = time.monotonic() + 30.0, None
    while time.monotonic() < deadline and not (live and live["log"]["rows"]):
        time.sleep(0.2)  # the summary is rewritten every 5 s while the run goes on, in place:
        try:  # a read may catch a rewrite half done
            live = summary(out)
        except ValueError:
            live = None
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert resident is not None and resident < 150.0  # an hour's run holds no more than a short one's
    assert live["ended"] == RUNNING and live["cycles"] > 0 and live["log"]["rows"] > 0
    s = summary(out)
    assert s["ended"] == "signal SIGTERM" and rows_of(out) == s["cycles"] == s["log"]["rows"] >= 1500
    assert s["loop"]["compute_us"]["samples"] == s["cycles"]  # the percentiles count every cycle
    t = load(out)["t"]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)  # every cycle once, in order


def _limit_file_size() -> None:
    """In the child: files may not grow past 200 kB, and the kernel refuses the write as on a full disk."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))


def test_a_log_that_cannot_be_written_stops_but_the_robot_runs_on(tmp_path, free_base, key_file) -> None:
    base, out = free_base(), tmp_path / "robot"
    res = subprocess.run(tdpa("robot", "fr3-circle", "--bind", f"127.0.0.1:{base}", "--peer", f"127.0.0.1:{base + 1}",
                              "--out", str(out), "--key-file", str(key_file), "--duration", "4"),
                         capture_output=True, text=True, timeout=120, preexec_fn=_limit_file_size)
    assert res.returncode == 0, res.stderr
    s = summary(out)
    assert s["ended"] == "duration" and s["cycles"] == 4000 and s["stable"]  # control went on to the end
    assert "writing the log failed" in s["log"]["stopped"]
    lines = [line for line in res.stderr.splitlines() if "writing the log failed" in line]
    assert len(lines) == 1  # said once
    rows = rows_of(out)
    assert 0 < rows == s["log"]["rows"] < 4000  # q_r.npy (56 bytes a row) hit the limit after about 3500
    t = load(out)["t"]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)  # the rows before the failure, whole and in order
