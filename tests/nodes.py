"""Helpers of the integration tests: start tdpa processes and read what they wrote."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from common import runlog

FR3 = ["--set", "scenario.evaluation_start_s=1.0"]


def tdpa(*args: str) -> list[str]:
    """The command line of ``tdpa ARGS`` with this interpreter."""
    return [sys.executable, "-m", "tdpa", *args]


def summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def start_node(kind: str, base: int, out: Path, duration: float, key: Path, *extra: str) -> subprocess.Popen:
    """``tdpa robot`` on port ``base`` or ``tdpa cloud`` on ``base + 1``, talking directly to each other."""
    me, peer = (base, base + 1) if kind == "robot" else (base + 1, base)
    return subprocess.Popen(tdpa(kind, "fr3-circle", "--bind", f"127.0.0.1:{me}", "--peer", f"127.0.0.1:{peer}",
                                 "--duration", str(duration), "--out", str(out), "--key-file", str(key), *FR3,
                                 *extra),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def wait_running(folder: Path, timeout_s: float = 60.0) -> int:
    """Wait for a node's 'ready' file (its loop is about to start); return its pid from the start-up summary."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if (folder / "ready").exists():
            pid = int(summary(folder)["pid"])
            assert pid > 1, pid  # never signal a process group by accident
            return pid
        time.sleep(0.02)
    raise TimeoutError(f"{folder} never became ready")


def scheduling_stall(*nodes: dict) -> bool:
    """True if a node's loop stood still for more than 10 ms although no cycle's own work took 10 ms of
    CPU: the process was runnable at real-time priority and not scheduled (this box is a shared 2-vCPU
    VM), between cycles or in the middle of one (its wall time 5 ms beyond its CPU time). Pass every
    node of a run: time the hypervisor steals may be booked as the guest thread's CPU time."""
    return any(n["loop"]["period_error_us"]["max"] > 10_000
               and (n["loop"]["compute_us"]["max"] < 10_000 or n["loop"]["compute_us"]["off_cpu_max"] > 5_000)
               for n in nodes)


def machine_stall_ms(run: Path) -> dict[str, float]:
    """Per node of ``run`` (its robot's and cloud's logs), the longest pause [ms] between two cycles of
    its loop during which the other node's loop lost at least 5 ms as well, 0 if none: the machine stood
    still, not the node. On this VM such a pause may be booked as the stalled thread's CPU time, which
    :func:`scheduling_stall` cannot tell from work; in every one seen, the other node's cycles came
    1.5-6 ms apart meanwhile, where they otherwise keep within 1.5 ms."""
    clocks = {node: runlog.load(run / node)["t_clock"] for node in ("robot", "cloud")}
    longest = dict.fromkeys(clocks, 0.0)
    for node, other in (("robot", "cloud"), ("cloud", "robot")):
        t, o = clocks[node], clocks[other]
        og = np.diff(o)
        for j in np.flatnonzero(np.diff(t) > 0.010):
            overlap = (o[1:] > t[j]) & (o[:-1] < t[j + 1]) & (og > 0.0015)
            if np.sum(og[overlap] - 0.001) >= 0.005:
                longest[node] = max(longest[node], float(t[j + 1] - t[j]) * 1e3)
    return longest
