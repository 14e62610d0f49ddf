"""Helpers of the integration tests: start tdpa processes and read what they wrote."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from common.errors import ConfigError
from common.runtime import runlog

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


def wait_rows(folder: Path, rows: int, timeout_s: float = 60.0) -> int:
    """Wait until a running node's streamed log holds at least ``rows`` rows; return how many it holds."""
    deadline = time.monotonic() + timeout_s
    unreadable = ""
    while time.monotonic() < deadline:
        if (folder / runlog.LOG_DIR / "t.npy").is_file():
            try:
                have = runlog.rows_of(folder)
            except ConfigError as exc:  # the node is creating its columns: one has no header yet
                have, unreadable = 0, f" (last: {exc})"
            if have >= rows:
                return have
        time.sleep(0.05)
    raise TimeoutError(f"{folder}: the log never reached {rows} rows{unreadable}")
