"""Figures shared by the robot's and the cloud's summaries: packets, round trips, success windows."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from common.config import Scenario
from common.envelope import Security
from common.channel import Port
from common.realtime import enter_loop
from common.scheduler import FixedRateScheduler
from common.receiver import Receiver
from common.runlog import LogStream, RunLog
from common.summary import PASSIVITY_TOL_J, write_summary
from common.udp_endpoint import UdpEndpoint


NO_CLEAN_EXIT = "no clean exit: the process crashed or was killed (this is its start-up summary)"


def packets(endpoint: UdpEndpoint, rx: Receiver) -> dict:
    """Sent, received, applied, and every dropped datagram under its reason (common.receiver.REASONS)."""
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


def rtt_ms(samples_ns: np.ndarray) -> dict:
    """p50/p99 of the round trips [ms] measured from the echo fields (our own clock only)."""
    if samples_ns.size == 0:
        return {"p50": None, "p99": None, "samples": 0}
    ms = samples_ns / 1e6
    return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)), "samples": int(ms.size)}


def success_rate(fresh: np.ndarray, window: int = 100) -> dict:
    """libfranka's ``control_command_success_rate``: the share of cycles with a fresh command,
    overall and in the worst ``window``-cycle window. ``fresh``: one bool per cycle of the session."""
    if fresh.size == 0:
        return {"overall": 0.0, "worst_window": 0.0, "window_cycles": window}
    f = fresh.astype(float)
    worst = float(np.convolve(f, np.ones(window), "valid").min() / window) if f.size >= window else float(f.mean())
    return {"overall": float(f.mean()), "worst_window": worst, "window_cycles": window}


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


def identity(node: str, scenario: Scenario, security: Security, session: int) -> dict:
    """The fields that name a node's run in its summaries: node, scenario, variant, security."""
    return {"node": node, "scenario": scenario.scenario.name, "variant": scenario.variant,
            "security": {"mode": security.mode, "session": f"{session:016x}"}}


def start_outputs(out: Path, log: RunLog, summary: dict) -> LogStream:
    """Before the loop: a start-up ``summary.json`` that says the run has not ended cleanly (a kill -9
    leaves it), and the streamed ``log.part``. ``summary``: the node's :func:`identity`."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "log.npz").unlink(missing_ok=True)  # a folder reused: never leave an older complete log
    write_summary(out / "summary.json", {**summary, "ended": NO_CLEAN_EXIT, "pid": os.getpid(),
                                         "started_unix_s": time.time()})
    return LogStream(log, out / "log.part")


def begin_loop(out: Path, log: RunLog, ident: dict, sched: FixedRateScheduler, rt_priority: int | None,
               cpu: int | None) -> tuple[LogStream, dict]:
    """Everything between a node's set-up and its first cycle: the start-up outputs, the real-time
    policy (:func:`common.realtime.enter_loop`), the 'ready' file a launcher waits for, the first
    deadline. Returns the log stream and the policy that took effect."""
    stream = start_outputs(out, log, ident)
    realtime = enter_loop(sched, rt_priority, cpu)
    (out / "ready").touch()  # bound and about to loop: a launcher may start the peer now
    sched.start()
    return stream, realtime


def write_outputs(out: Path, log: RunLog, summary: dict, stream: LogStream) -> None:
    """``out/log.npz`` and the final ``out/summary.json``; the streamed ``log.part`` goes."""
    out.mkdir(parents=True, exist_ok=True)
    log.save(out / "log.npz")
    stream.close(remove=True)
    write_summary(out / "summary.json", summary)
