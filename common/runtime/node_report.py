"""Figures shared by the robot's and the cloud's summaries: packets, round trips, success windows."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from common.config.scenario import Scenario
from common.wire.envelope import Security
from common.channel import Port
from common.runtime.histogram import Histogram
from common.runtime.realtime import enter_loop
from common.runtime.records import FIELDS
from common.runtime.recorder import LogOptions, Recorder
from common.runtime.scheduler import FixedRateScheduler
from common.wire.receiver import Receiver
from common.runtime.status import InPlaceFile
from common.runtime.summary import PASSIVITY_TOL_J, summary_json
from common.wire.udp_endpoint import UdpEndpoint


NO_CLEAN_EXIT = "no clean exit: the process crashed or was killed (this is its start-up summary)"
RUNNING = "no clean exit yet: running (this summary is rewritten every 5 s; a kill -9 leaves the last)"


def packets(endpoint: UdpEndpoint, rx: Receiver) -> dict:
    """Sent, received, applied, and every dropped datagram under its reason (common.wire.receiver.REASONS)."""
    c = rx.counters
    dropped = c.dropped()
    return {"sent": endpoint.sent, "send_errors": endpoint.send_errors, "received": c.received,
            "fresh": c.fresh, "lost_est": rx.lost_estimate, **dropped,
            "hostile": sum(v for k, v in dropped.items() if k not in ("stale", "replayed", "config_mismatch")),
            "last_drop_reason": rx.last_error or None, "peer_sessions": rx.session_changes,
            "config_mismatch_detail": rx.mismatch or None}


def tell_mismatch(node: str, rx: Receiver, told: bool) -> bool:
    """Print once on stderr what differs from a peer whose configuration is not ours; True once told."""
    if rx.mismatch and not told:
        print(f"{node}: refusing the peer's packets, its configuration differs: {rx.mismatch}", file=sys.stderr)
        return True
    return told


def rtt_ms(samples_ns: Histogram) -> dict:
    """p50/p99 of the round trips [ms] measured from the echo fields (our own clock only), over the run."""
    if not samples_ns.total:
        return {"p50": None, "p99": None, "samples": 0}
    return {"p50": samples_ns.percentile(50) / 1e6, "p99": samples_ns.percentile(99) / 1e6,
            "samples": samples_ns.total}


class SuccessRate:
    """libfranka's ``control_command_success_rate`` in constant memory: :meth:`add` one bool per cycle
    of the session (a fresh command or not); the share of fresh cycles overall and in the worst
    ``window``-cycle window."""

    def __init__(self, window: int = 100) -> None:
        self.window = window
        self.cycles = self.fresh = 0
        self._ring = bytearray(window)  # 1: that cycle was fresh (a bytearray: cheaper per cycle than numpy)
        self._in_window = 0  # fresh cycles among the last ``window``
        self.worst = window  # the fewest fresh cycles of any full window

    def add(self, fresh: bool) -> None:
        i = self.cycles % self.window
        self._in_window += fresh - self._ring[i]
        self._ring[i] = fresh
        self.cycles += 1
        self.fresh += fresh
        if self.cycles >= self.window and self._in_window < self.worst:
            self.worst = self._in_window

    def figures(self) -> dict:
        if not self.cycles:
            return {"overall": 0.0, "worst_window": 0.0, "window_cycles": self.window}
        overall = self.fresh / self.cycles
        worst = self.worst / self.window if self.cycles >= self.window else overall
        return {"overall": overall, "worst_window": worst, "window_cycles": self.window}


def port_figures(port: Port, side: int) -> dict:
    """A node's passivity figures: its port's ``W >= 0`` at every step where its PC could act (with
    the running-max rule, this side's share of the channel's passivity; a deficit the torque limits
    left counts), the lowest W over all steps, the largest deficit the epsilon gate left (a flow
    below sqrt(epsilon), which the PC cannot divide by; the next ungated step repairs it), the PC's
    peak and activity, and what the ``w_max`` bound cut."""
    coef = "alpha_max" if side == 1 else "beta_max"
    return {"passivity_ok": min(port.w_min_acting, -port.limited_deficit_max) >= -PASSIVITY_TOL_J,
            f"w{side}_min_J": port.w_min, "gated_deficit_max_J": port.gated_deficit_max, coef: port.coef_max,
            "pc_active_steps": port.active_steps, "pc_gated_steps": port.gated_steps,
            "pc_limited_steps": port.limited_steps, "limited_deficit_max_J": port.limited_deficit_max,
            f"w{side}_cut_J": port.e_cut}


def robot_figures(port: Port, safe_mode: dict, success: SuccessRate, limits: dict) -> dict:
    """The robot's figures, one schema in the robot node's summary and in lockstep's ``robot``: the
    command success rate over the session's cycles, ``safe_mode`` (RobotCore.safe_mode_summary), the
    port's :func:`port_figures` and the plant's ``limits``."""
    return {"command_success_rate": success.figures(), "safe_mode": safe_mode, **port_figures(port, 1), **limits}


def cloud_figures(port: Port, robot_link: dict) -> dict:
    """The cloud's figures, one schema in the cloud node's summary and in lockstep's ``cloud``:
    ``robot_link`` (CloudCore.link_summary) and the port's :func:`port_figures`."""
    return {"robot_link": robot_link, **port_figures(port, 2)}


def identity(node: str, scenario: Scenario, security: Security, session: int) -> dict:
    """The fields that name a node's run in its summaries: node, scenario, variant, security."""
    return {"node": node, "scenario": scenario.scenario.name, "variant": scenario.variant,
            "security": {"mode": security.mode, "session": f"{session:016x}"}}


SUMMARY_EVERY_NS = 5_000_000_000  # a running node rewrites its summary.json this often [ns]
SUMMARY_FIRST_NS = 1_000_000_000  # ... first this long after its loop starts [ns]


class LiveSummary:
    """A node's ``summary.json``: written at the start (it says the run has not ended: a kill -9
    leaves it), rewritten a second after the loop starts and then every ``SUMMARY_EVERY_NS`` while the
    run goes on, so a long run can be
    watched (``watch cat OUT/robot/summary.json``), and written at the end. Rewritten in place
    (common/runtime/status.py, :class:`~common.runtime.status.InPlaceFile`), from the loop's slack."""

    def __init__(self, out: Path, ident: dict) -> None:
        self.file = InPlaceFile(out / "summary.json")
        self.started = {"pid": os.getpid(), "started_unix_s": time.time()}
        self.next_ns = 0
        self.file.write(summary_json({**ident, "ended": NO_CLEAN_EXIT, **self.started}))

    def due(self, now_ns: int) -> bool:
        if not self.next_ns:  # the loop's first cycle: the first rewrite a second later
            self.next_ns = now_ns + SUMMARY_FIRST_NS
        return now_ns >= self.next_ns

    def write(self, now_ns: int, summary: dict) -> None:
        """The summary so far, said to be of a run still going."""
        self.file.write(summary_json({**summary, "ended": RUNNING, **self.started}))
        self.next_ns = now_ns + SUMMARY_EVERY_NS

    def close(self, summary: dict) -> None:
        """The final summary."""
        self.file.write(summary_json(summary))
        self.file.close()


def begin_loop(out: Path, n_dof: int, ident: dict, sched: FixedRateScheduler, rt_priority: int | None,
               cpu: int | None, log: LogOptions, fields: dict = FIELDS) -> tuple[Recorder, LiveSummary, dict]:
    """Everything between a node's set-up and its first cycle: the start-up summary, the recorder that
    streams the log to ``out/log/`` as ``log`` says (in the schema ``fields``), the real-time policy
    (:func:`common.runtime.realtime.enter_loop`), the 'ready' file a launcher waits for, the first
    deadline. Returns the recorder, the live summary and the policy that took effect."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "log.npz").unlink(missing_ok=True)  # a folder of an earlier version reused: never leave its log
    live = LiveSummary(out, ident)
    recorder = Recorder(n_dof, folder=out, options=log, fields=fields)
    realtime = enter_loop(sched, rt_priority, cpu)
    (out / "ready").touch()  # bound and about to loop: a launcher may start the peer now
    sched.start()
    return recorder, live, realtime


def log_figures(recorder: Recorder) -> dict:
    """``log`` of a node summary: the rows on disk, every how many cycles, and why it stopped early."""
    return {"rows": recorder.on_disk, "every_cycles": recorder.every, "stopped": recorder.failed or None}


class LogWarning:
    """Says once on stderr that the log stopped (a full disk, its size limit): the run goes on."""

    def __init__(self, node: str) -> None:
        self.node = node
        self.told = False

    def check(self, recorder: Recorder) -> None:
        if recorder.failed and not self.told:
            print(f"{self.node}: warning: {recorder.failed}", file=sys.stderr)
            self.told = True
