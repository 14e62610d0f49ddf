"""Tele-operation as processes (tdpa/launcher.py): the slave (robot node), the operator node and the shim on
loopback, with mode requests through the operator's control socket (``tdpa operator switch``)."""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np
import pytest

from common.runtime.status import read_status
from nodes import summary, tdpa


@pytest.mark.realtime
def test_operator_switch_during_a_run_switches_the_slave_and_back(tmp_path, free_base) -> None:
    base = free_base()
    control = f"127.0.0.1:{base + 5}"
    # a run that lasts until the test stops it, once both switches are acknowledged: a fixed duration raced the
    # switches when the nodes started slowly (one core busy)
    run = subprocess.Popen(tdpa("run", "planar-teleop", "--duration", "60", "--base-port", str(base), "--quiet",
                                "--netem", "delay 20ms loss 3%", "--set", "teleop.switch=[]", "--out", str(tmp_path)),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    status = None
    while time.monotonic() < deadline and run.poll() is None:  # until the operator is in session
        status = read_status(tmp_path / "operator" / "status.json")
        if status and status.get("state") == "active":
            break
        time.sleep(0.1)
    assert status and status["state"] == "active", status

    def switch(mode: str) -> dict:
        res = subprocess.run(tdpa("operator", "switch", "--control", control, mode),
                             capture_output=True, text=True, timeout=30)
        assert res.returncode == 0, res.stderr
        return res.stdout

    assert "autonomous requested at epoch 1" in switch("autonomous")
    assert "(asked already)" in switch("autonomous")  # the same request twice: one switch
    time.sleep(1.5)
    assert "teleop requested at epoch 2" in switch("teleop")
    bad = subprocess.run(tdpa("operator", "switch", "--control", f"127.0.0.1:{base + 6}", "teleop", "--timeout", "0.2"),
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode != 0 and bad.stderr.count("\n") == 1 and "no operator answered" in bad.stderr
    while time.monotonic() < deadline and run.poll() is None:  # until the slave's ack of epoch 2 reached the operator
        status = read_status(tmp_path / "operator" / "status.json")
        if status and (status.get("mode"), status.get("epoch")) == ("teleop", 2):
            break
        time.sleep(0.1)
    run.send_signal(signal.SIGINT)
    out, err = run.communicate(timeout=90)
    assert run.returncode == 0, err
    robot, operator, merged = summary(tmp_path / "robot"), summary(tmp_path / "operator"), summary(tmp_path)
    assert robot["ended"] == "signal SIGTERM" and robot["stable"] and robot["passivity_ok"] and operator["passivity_ok"]
    # the switches with their cycles, at both nodes
    assert [m["transition"] for m in robot["modes"]] == ["T->A", "A->T"]
    assert [(m["mode"], m["epoch"]) for m in operator["modes"]] == [("autonomous", 1), ("teleop", 2)]
    assert all(m["ack_cycle"] > m["req_cycle"] for m in operator["modes"]) and operator["control_requests"] == 3
    assert merged["merged"] and merged["passivity_ok"]
    assert [m["t_slave"] is not None and m["t_req"] < m["t_slave"] < m["t_ack"] for m in merged["modes"]] == [True] * 2
    assert (tmp_path / "run.png").is_file()
    # the replayed recording on disk; the tele-operation after it streamed, every row
    with np.load(tmp_path / "robot" / "recording.npz") as rec:
        assert len(rec["q"]) == robot["recording_rows"] > 0
    part = tmp_path / "robot" / "recording.part" / "log"
    t, q = np.load(part / "t.npy"), np.load(part / "q.npy")
    assert len(t) > 100 and np.all(np.diff(t) > 0) and q.shape == (len(t), 2)
