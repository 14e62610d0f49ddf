"""Runs of any length: a node's memory does not depend on its duration, every cycle reaches the disk
far past the recorder's window, the summary is there to watch while the run goes on, and a log that
cannot be written stops without stopping the robot. The hour itself is `tdpa bench soak`'s; here,
counts and states of a few seconds, from three robot nodes run side by side (no cloud: each waits
under local damping and logs every cycle all the same)."""

from __future__ import annotations

import resource
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from common.runtime.node_report import RUNNING
from common.runtime.runlog import load, rows_of
from common.wire.keyfile import generate_key, write_key
from conftest import find_free_base
from nodes import summary, tdpa, wait_rows, wait_running
from tdpa.soak import rss_mb

pytestmark = pytest.mark.realtime

ROWS = 1500  # far past the window of 80 rows that 10-row chunks give


def _limit_file_size() -> None:
    """In the child: files may not grow past 100 kB, and the kernel refuses the write as on a full disk."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))


def _robot(out: Path, key: Path, *args: str, **popen) -> subprocess.Popen:
    base = find_free_base()
    proc = subprocess.Popen(tdpa("robot", "fr3-circle", "--bind", f"127.0.0.1:{base}", "--peer",
                                 f"127.0.0.1:{base + 1}", "--out", str(out), "--key-file", str(key), *args),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **popen)
    wait_running(out)  # bound: the next base found is another
    return proc


def _live(out: Path) -> dict:
    """The first live summary that counts logged rows (rewritten 1 s after the start, then every 5 s, in
    place: a read may catch a rewrite half done, and is then made again)."""
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        try:
            live = summary(out)
        except ValueError:
            live = None
        if live and live["log"]["rows"]:
            return live
        time.sleep(0.2)
    raise TimeoutError(f"{out}: no live summary with logged rows")


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("long")
    key = write_key(tmp / "test.key", generate_key())
    procs = {"an-hour": _robot(tmp / "an-hour", key, "--duration", "3600", "--log-chunk-rows", "10"),
             "no-duration": _robot(tmp / "no-duration", key, "--log-chunk-rows", "10"),
             "full-disk": _robot(tmp / "full-disk", key, "--duration", "2.5", preexec_fn=_limit_file_size)}
    seen = {}
    for name in ("an-hour", "no-duration"):
        out = tmp / name
        wait_rows(out, ROWS)
        seen[name] = {"resident_mb": rss_mb(int(summary(out)["pid"])), "live": _live(out)}
        procs[name].send_signal(signal.SIGTERM)
    result = {}
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=60)
        result[name] = {"code": proc.returncode, "stderr": err, "out": tmp / name, **seen.get(name, {})}
    return result


@pytest.mark.parametrize("name", ["an-hour", "no-duration"])
def test_a_long_run_starts_small_and_logs_every_cycle_past_its_window(runs: dict, name: str) -> None:
    run = runs[name]
    assert run["code"] == 0, run["stderr"]
    assert run["resident_mb"] is not None and run["resident_mb"] < 150.0  # an hour's run holds what a short one does
    live = run["live"]  # rewritten while the run goes on
    assert live["ended"] == RUNNING and live["cycles"] > 0 and live["log"]["rows"] > 0
    s = summary(run["out"])
    assert s["ended"] == "signal SIGTERM" and rows_of(run["out"]) == s["cycles"] == s["log"]["rows"] >= ROWS
    assert s["loop"]["compute_us"]["samples"] == s["cycles"]  # the percentiles count every cycle
    t = load(run["out"])["t"]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)  # every cycle once, in order


def test_a_log_that_cannot_be_written_stops_but_the_robot_runs_on(runs: dict) -> None:
    run = runs["full-disk"]
    assert run["code"] == 0, run["stderr"]
    s = summary(run["out"])
    assert s["ended"] == "duration" and s["cycles"] == 2500 and s["stable"]  # control went on to the end
    assert "writing the log failed" in s["log"]["stopped"]
    assert sum("writing the log failed" in line for line in run["stderr"].splitlines()) == 1  # said once
    rows = rows_of(run["out"])
    assert 0 < rows == s["log"]["rows"] < 2500  # q_r.npy (56 bytes a row) hit the limit after about 1780
    t = load(run["out"])["t"]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)  # the rows before the failure, whole and in order
