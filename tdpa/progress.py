"""``tdpa run``'s progress: one status line a second from the nodes' ``status.json`` files.

The nodes write theirs in the first cycle after each whole second of the host clock
(common/runtime/status.py); the launcher reads both half a second later, so that it sees the same second of
both. The tracking error is the robot's tool against the cloud's reference, ``|x_r - x_ref|`` in
3-D (as the report's final error), from the two files when they were sampled at most
``PAIR_TOL_S`` apart on the host clock; else, and for whatever a node has not written yet, "—".
"""

from __future__ import annotations

import math
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any, TextIO

from common.runtime.status import STATUS_NAME, read_status

PAIR_TOL_S = 0.003  # robot and cloud samples this close on the host clock make one error [s]
STALE_S = 1.5  # a status older than this [s] is not shown: the node stalled or ended
PHASE_S = 0.5  # read the files this long after each whole second of the host clock [s]
UNKNOWN = "—"


def _field(label: str, value: Any, fmt: str, width: int, unit: str = "", scale: float = 1.0) -> str:
    """``label`` and ``value * scale`` formatted (``fmt``) with its ``unit``, right-aligned in
    ``width``; "—" if the value is unknown (None, NaN)."""
    text = UNKNOWN if value is None or not math.isfinite(value) else format(value * scale, fmt) + unit
    return f"{label} {text:>{width}}"


def _fresh(status: dict[str, Any] | None, now_s: float | None) -> dict[str, Any] | None:
    """``status``, or None if it was written more than ``STALE_S`` before ``now_s`` [s]."""
    if status is None or now_s is None:
        return status
    return status if now_s - status.get("t_clock_s", -math.inf) <= STALE_S else None


def tracking_error_m(robot: dict[str, Any] | None, cloud: dict[str, Any] | None) -> float | None:
    """``|x_r - x_ref|`` [m] from one second's robot and cloud status; None unless both have the
    position and were sampled within ``PAIR_TOL_S`` of each other."""
    if not robot or not cloud or robot.get("x_r") is None or cloud.get("x_ref") is None:
        return None
    if abs(robot["t_clock_s"] - cloud["t_clock_s"]) > PAIR_TOL_S:
        return None
    return math.dist(robot["x_r"], cloud["x_ref"])


def status_line(robot: dict[str, Any] | None, cloud: dict[str, Any] | None, *, now_s: float | None = None) -> str:
    """One line from the robot's and the cloud's status (None: no file yet). ``now_s`` [s], the host
    clock: a status older than ``STALE_S`` counts as none (None: take them as they are)."""
    robot, cloud = _fresh(robot, now_s), _fresh(cloud, now_s)
    r, c = robot or {}, cloud or {}
    return " | ".join([
        _field("t", r.get("t_s"), ".1f", 7, " s"),
        _field("err", tracking_error_m(robot, cloud), ".1f", 8, " mm", 1e3),
        _field("RTT", r.get("rtt_ms"), ".1f", 8, " ms"),
        _field("success", r.get("success"), ".1%", 6),
        _field("PC α", r.get("alpha_active"), ".1%", 6) + " " + _field("β", c.get("beta_active"), ".1%", 6),
        f"robot {r.get('state', UNKNOWN)}",
    ])


def teleop_status_line(robot: dict[str, Any] | None, operator: dict[str, Any] | None, *,
                       now_s: float | None = None) -> str:
    """One line of a tele-operation run from the slave's (the robot node's) and the operator's status: the
    slave's time, RTT, success and PC activity, the slave's mode, and what the operator asked at which epoch."""
    robot, operator = _fresh(robot, now_s), _fresh(operator, now_s)
    r, o = robot or {}, operator or {}
    asked = f"asked {o['mode_req']} (epoch {o['epoch']})" if o else f"operator {UNKNOWN}"
    return " | ".join([
        _field("t", r.get("t_s"), ".1f", 7, " s"),
        _field("RTT", r.get("rtt_ms"), ".1f", 8, " ms"),
        _field("success", r.get("success"), ".1%", 6),
        _field("PC α", r.get("alpha_active"), ".1%", 6),
        f"slave {r.get('mode', UNKNOWN)}, {asked}",
        f"robot {r.get('state', UNKNOWN)}",
    ])


def _print(stream: TextIO, line: str, tty: bool, width: int) -> int:
    """On a terminal, overwrite the previous line (padded to its width, cut to the terminal's, as a
    wrapped line could not be overwritten); elsewhere, a new line. Returns the width written."""
    if tty:
        line = line[:shutil.get_terminal_size().columns - 1]
    stream.write(f"\r{line.ljust(width)}" if tty else f"{line}\n")
    stream.flush()
    return max(width, len(line))


def watch(robot: subprocess.Popen, out: Path, stream: TextIO, *, deadline: float, peer: str = "cloud") -> None:
    """While the ``robot`` process runs (the run's time is its), until the host clock reaches
    ``deadline`` [s, time.monotonic]: one status line a second from ``out/robot`` and ``out/PEER`` (the
    cloud's, or in tele-operation the operator's) on ``stream``."""
    line_of = teleop_status_line if peer == "operator" else status_line
    tty = stream.isatty()
    width = 0
    due = math.floor(time.monotonic()) + PHASE_S
    while time.monotonic() < deadline and robot.poll() is None:
        now = time.monotonic()
        if now >= due:
            line = line_of(read_status(out / "robot" / STATUS_NAME), read_status(out / peer / STATUS_NAME), now_s=now)
            width = _print(stream, line, tty, width)
            due = math.floor(now - PHASE_S) + 1 + PHASE_S
        time.sleep(0.05)  # notice the robot's end within 50 ms
    if tty and width:
        stream.write("\n")
        stream.flush()
