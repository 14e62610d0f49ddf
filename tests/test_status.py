"""``tdpa run``'s progress: the nodes' status files, the status line, the watcher and the run's PNG."""

from __future__ import annotations

import io
import subprocess
from pathlib import Path

import numpy as np
import pytest

from common.errors import ConfigError
from common.runtime.runlog import LOG_DIR, ColumnWriter, RunLog
from common.runtime.status import STATUS_NAME, StatusFile, read_status, share
from nodes import summary, tdpa
from tdpa import progress
from tdpa.plots import real_run_figure
from tdpa.progress import UNKNOWN, status_line, tracking_error_m

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

ROBOT = {"node": "robot", "t_s": 12.04, "t_clock_s": 100.0004, "state": "active", "x_r": [0.5, 0.0, 0.2],
         "rtt_ms": 82.14, "success": 0.9691, "alpha": 3.5, "alpha_active": 0.032}
CLOUD = {"node": "cloud", "t_s": 11.9, "t_clock_s": 100.0009, "session": True, "x_ref": [0.5, 0.003, 0.196],
         "x_c": [0.5, 0.0, 0.2], "beta": 0.0, "beta_active": 0.0}


def test_status_line_shows_each_figure_with_its_unit() -> None:
    line = status_line(ROBOT, CLOUD)
    assert "\n" not in line
    for part in ("t  12.0 s", "err   5.0 mm", "RTT  82.1 ms", "success  96.9%", "PC α   3.2% β   0.0%",
                 "robot active"):
        assert part in line, (part, line)


def test_status_line_prints_dashes_for_what_is_not_known() -> None:
    nothing = status_line(None, None)
    assert nothing.count(UNKNOWN) == 7 and "mm" not in nothing and nothing.endswith(f"robot {UNKNOWN}")
    waiting = dict(CLOUD, t_s=None, session=False, x_ref=None, x_c=None, beta_active=None)
    line = status_line(dict(ROBOT, success=None, state="waiting", rtt_ms=None), waiting)
    assert "t  12.0 s" in line and f"err {UNKNOWN:>8}" in line and f"RTT {UNKNOWN:>8}" in line
    assert f"β {UNKNOWN:>6}" in line and "robot waiting" in line
    assert f"err {UNKNOWN:>8}" in status_line(ROBOT, None)  # no cloud file yet: no error, the rest shown
    assert "RTT  82.1 ms" in status_line(ROBOT, None)


def test_the_tele_operation_line_shows_the_slaves_mode_and_the_operators_request() -> None:
    slave = dict(ROBOT, mode="teleop")
    operator = {"node": "operator", "t_s": 11.9, "t_clock_s": 100.0009, "state": "active", "mode": "teleop",
                "mode_req": "autonomous", "epoch": 1, "alpha": 0.0}
    line = progress.teleop_status_line(slave, operator)
    for part in ("t  12.0 s", "RTT  82.1 ms", "success  96.9%", "PC α   3.2%", "slave teleop, asked autonomous (epoch 1)",
                 "robot active"):
        assert part in line, (part, line)
    assert "err" not in line and f"operator {UNKNOWN}" in progress.teleop_status_line(slave, None)


def test_tracking_error_needs_both_nodes_sampled_at_the_same_time() -> None:
    assert tracking_error_m(ROBOT, CLOUD) == pytest.approx(0.005)
    assert tracking_error_m(ROBOT, dict(CLOUD, t_clock_s=100.0004 + progress.PAIR_TOL_S * 2)) is None
    assert tracking_error_m(ROBOT, dict(CLOUD, x_ref=None)) is None and tracking_error_m(None, CLOUD) is None


def test_a_stale_status_counts_as_none() -> None:
    fresh = status_line(ROBOT, CLOUD, now_s=100.5)
    stale = status_line(ROBOT, CLOUD, now_s=100.0 + progress.STALE_S + 0.5)
    assert "RTT  82.1 ms" in fresh and stale == status_line(None, None)


def test_status_file_round_trip_and_a_shorter_record_after_a_longer(tmp_path) -> None:
    path = tmp_path / "robot" / STATUS_NAME  # the folder is made
    status = StatusFile(path)
    assert read_status(path) is None  # created empty: no status yet
    assert status.due(0) and status.due(123)
    status.write(1_200_000_000, {"node": "robot", "state": "waiting" * 200, "x_r": [0.5, 0.0, 0.2]})  # > 1 KiB
    assert read_status(path)["state"] == "waiting" * 200
    assert not status.due(1_999_999_999) and status.due(2_000_000_000)  # the next whole second
    status.write(2_000_300_000, {"node": "robot", "success": None, "x_r": [0.4, 0.1, 0.2]})
    status.close()
    assert read_status(path) == {"node": "robot", "success": None, "x_r": [0.4, 0.1, 0.2],
                                 "t_clock_s": pytest.approx(2.0003)}
    StatusFile(path).close()
    assert read_status(path) is None  # a new run empties the old file


def test_a_record_caught_half_written_is_not_taken(tmp_path) -> None:
    path = tmp_path / STATUS_NAME
    status = StatusFile(path)
    status.write(1_000_000_000, {"x_r": [0.5, 0.0, 0.2]})
    old = path.read_bytes()
    status.write(2_000_000_000, {"x_r": [0.6, 0.1, 0.3]})
    status.close()
    new = path.read_bytes()
    assert len(new) == len(old) and read_status(path) is not None
    for cut in (10, old.index(b"x_r"), old.index(b"seq_end") + len('seq_end": ')):
        for torn in (new[:cut] + old[cut:], old[:cut] + new[cut:]):  # a reader overtaken by the write, or ahead
            path.write_bytes(torn)
            assert read_status(path, attempts=1) is None, torn
    path.write_bytes(b"")
    assert read_status(path, attempts=1) is None
    assert read_status(tmp_path / "missing.json") is None


def test_since_and_share_give_the_last_interval(tmp_path) -> None:
    status = StatusFile(tmp_path / STATUS_NAME)
    assert status.since("fresh", 500) == 500 and status.since("fresh", 1480) == 980
    status.close()
    assert share(980, 1000) == 0.98 and share(0, 0) is None


class _Proc:
    """A process that ends once the fake clock reaches ``until``."""

    def __init__(self, clock: list[float], until: float) -> None:
        self.clock, self.until = clock, until

    def poll(self) -> int | None:
        return 0 if self.clock[0] >= self.until else None


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("tty", [False, True])
def test_watch_prints_a_line_a_second_until_the_robot_ends(tmp_path, monkeypatch, tty: bool) -> None:
    clock = [100.2]  # a fake host clock: each of the watcher's sleeps advances it
    monkeypatch.setattr(progress.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(progress.time, "sleep", lambda s: clock.__setitem__(0, clock[0] + s))
    status = StatusFile(tmp_path / "robot" / STATUS_NAME)
    status.write(99_800_000_000, dict(ROBOT))  # 0.7 s old at the first line, stale at the next
    status.close()
    stream = _Tty() if tty else io.StringIO()
    progress.watch(_Proc(clock, 103.2), tmp_path, stream, deadline=1e9)
    text = stream.getvalue()
    lines = text.replace("\r", "\n").split("\n")
    lines = [line.rstrip() for line in lines if line.strip()]
    assert len(lines) == 3  # at 100.5, 101.5 and 102.5 s
    assert "RTT  82.1 ms" in lines[0] and f"err {UNKNOWN:>8}" in lines[0]  # the cloud wrote nothing
    assert all(f"RTT {UNKNOWN:>8}" in line for line in lines[1:])  # the robot's status went stale
    assert text.count("\r") == (3 if tty else 0) and text.endswith("\n")


def _logs(folder: Path, *, session: bool = True) -> None:
    """A robot's and a cloud's made-up log of 0.5 s on the same host clock (the cloud 1 ms behind)."""
    n, rows = 2, 500
    t = np.arange(rows) * 1e-3
    angle = np.stack([np.cos(2 * np.pi * t), np.sin(2 * np.pi * t), np.full(rows, 0.2)], axis=1)
    for node in ("robot", "cloud"):
        a = RunLog(rows, n).arrays
        a["t"][:], a["t_clock"][:] = t, 50.0 + t + (0.001 if node == "cloud" else 0.0)
        if node == "robot":
            a["x_r"][:] = 0.1 * angle + 0.002
            a["alpha"][:] = np.where(t > 0.25, 20.0, 0.0)
            for k in ("E1_in", "E1_out", "E1_diss", "S1", "W1"):
                a[k][:] = 0.01 * t
        else:
            a["x_ref"][:] = 0.1 * angle if session else np.nan
            a["x_c"][:] = 0.1 * angle + 0.001
            a["beta"][:] = 0.0
            for k in ("E2_in", "E2_out", "E2_diss", "S2", "W2", "drift"):
                a[k][:] = 0.02 * t
        writer = ColumnWriter(folder / node / LOG_DIR, n)
        writer.append({name: [arr] for name, arr in a.items()})
        writer.close()


def test_real_run_figure_writes_a_png_from_the_two_logs(tmp_path) -> None:
    _logs(tmp_path)
    path = real_run_figure(tmp_path, tmp_path / "run.png")
    assert path == tmp_path / "run.png" and path.read_bytes()[:8] == PNG_SIGNATURE
    (tmp_path / "summary.json").write_text('{"scenario": "s", "variant": "modified", "netem": null, '
                                           '"mse_m2": 1e-5, "passivity_ok": true, "evaluation_start_s": 0.2}')
    assert real_run_figure(tmp_path, tmp_path / "titled.png", scheme="wave").read_bytes()[:8] == PNG_SIGNATURE


def test_real_run_figure_without_a_session_says_so(tmp_path) -> None:
    _logs(tmp_path, session=False)
    with pytest.raises(ConfigError, match="never received a state packet"):
        real_run_figure(tmp_path, tmp_path / "run.png")
    assert not (tmp_path / "run.png").exists()


@pytest.mark.realtime
def test_tdpa_run_prints_status_lines_and_writes_the_png(tmp_path, free_base) -> None:
    res = subprocess.run(tdpa("run", "planar-fig5", "--duration", "3", "--base-port", str(free_base()),
                              "--out", str(tmp_path)), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    status = [line for line in lines if line.startswith("t ") and "| robot " in line]
    assert status and any("robot active" in line and "ms" in line for line in status), res.stdout
    assert lines[-1] == f"wrote {tmp_path / 'run.png'}"
    assert (tmp_path / "run.png").read_bytes()[:8] == PNG_SIGNATURE
    assert summary(tmp_path)["merged"] and read_status(tmp_path / "robot" / STATUS_NAME)["node"] == "robot"
    assert read_status(tmp_path / "cloud" / STATUS_NAME)["session"] is True
