"""The cloud node: the cloud core behind a UDP socket, at 1 kHz on the wall clock.

The same thin shell as the robot's: scheduler, drain, step, send, record. Before the first state
packet the cloud waits (sends nothing); the duration and the log count from the session's start, and
a cloud that sees no robot for the whole duration gives up. Session cycles without a fresh state are
counted as idle.

Phase lock: the cloud's 1 kHz grid is its own, but it slides (by at most 20 us a cycle) so that it
wakes ``LEAD_NS`` after the robot's state packets arrive. Its commands then reach the robot in the
middle of the robot's period, far from the instant at which the robot drains its socket; with two
free-running grids, a phase near that instant would cost fresh commands to jitter. The arrival time
comes from sleeping in ``select`` on the socket until the cycle's spin phase.
"""

from __future__ import annotations

import math
import select
import time
from pathlib import Path
from typing import Callable

import numpy as np

from cloud_node.core import CloudCore
from common.config import Scenario
from common.envelope import Security, new_session_id
from common.node_report import (begin_loop, identity, packets, port_figures, rtt_ms, tell_mismatch,
                                 write_outputs)
from common.runlog import RunLog
from common.realtime import leave_loop
from common.scheduler import FixedRateScheduler
from common.status import STATUS_NAME, StatusFile, share
from common.udp_endpoint import UdpEndpoint

DEFAULT_CAPACITY_S = 600.0
LEAD_NS = 150_000  # wake this long after a state packet arrives (more than the spin, so that select sees it)
PLL_GAIN = 0.05


def _status(status: StatusFile, core: CloudCore, t_s: float | None, session_cycles: int) -> dict:
    """This second's ``status.json``: the time since the session's start ``t_s`` [s] (None before
    it), this cycle's reference ``x_ref`` and virtual tool ``x_c`` [m], beta now [rad/(N·m·s)] and the
    share of the last second's session cycles in which the PC acted (``beta_active``)."""
    started = core.started
    return {"node": "cloud", "t_s": t_s, "session": started,
            "x_ref": core.x_ref.tolist() if started else None, "x_c": core.controller.x.tolist() if started else None,
            "beta": core.port.coef,
            "beta_active": share(status.since("pc", core.port.active_steps), status.since("cycles", session_cycles))}


class _ArrivalSleep:
    """A scheduler sleep that notes when the socket first becomes readable in a cycle.

    ``select.select`` has microsecond timeouts; epoll and poll round up to whole milliseconds, which
    oversleeps a 1 kHz deadline.
    """

    def __init__(self, sock) -> None:
        self.sock = sock
        self.arrival = -1

    def __call__(self, seconds: float) -> None:
        if self.arrival < 0:
            if select.select([self.sock], [], [], seconds)[0]:
                self.arrival = time.monotonic_ns()
        else:
            time.sleep(seconds)


def run_cloud(scenario: Scenario, *, bind: tuple[str, int], peer: tuple[str, int], duration_s: float | None,
              out: Path, security: Security, stop: Callable[[], bool], stop_reason: Callable[[], str] = lambda: "",
              rt_priority: int | None = 50, cpu: int | None = None) -> dict:
    """Run until ``duration_s`` [s] (None: until stopped); write ``out/log.npz`` and ``out/summary.json``
    (the log also streamed to ``out/log.part`` while running).

    security: packet authentication; rt_priority: SCHED_FIFO priority to ask for (None: stay
    SCHED_OTHER); cpu: pin to this CPU.
    """
    session_id = new_session_id()
    core = CloudCore.from_scenario(scenario, security, session_id)
    ts_ns = int(round(scenario.scenario.ts_s * 1e9))
    steps = int(round(duration_s / scenario.scenario.ts_s)) if duration_s else None
    capacity = steps or int(DEFAULT_CAPACITY_S / scenario.scenario.ts_s)
    log = RunLog(capacity, core.n)
    a = log.arrays
    rtts = np.zeros(capacity, dtype=np.int64)
    n_rtt = idle = 0
    endpoint = UdpEndpoint(bind, peer)
    arrivals = _ArrivalSleep(endpoint.sock)
    sched = FixedRateScheduler(ts_ns, capacity=capacity, sleep=arrivals)
    port = core.port
    end_reason = "duration"
    ident = identity("cloud", scenario, security, session_id)
    status = StatusFile(out / STATUS_NAME)
    stream, realtime = begin_loop(out, log, ident, sched, rt_priority, cpu)
    told = False  # what differs from a misconfigured peer, said once on stderr
    t0 = None
    k = 0  # cycles since this process started
    j = 0  # cycles since the session started: the run's duration and the log count these
    try:
        while True:
            if steps is not None and (j >= steps or (not core.started and k >= steps)):
                end_reason = "duration" if core.started else "no robot within the duration"
                break
            arrivals.arrival = -1
            upcoming = sched.deadline
            now = sched.wait()
            if arrivals.arrival >= 0:  # phase of the arrival in the period before this wake
                phase = arrivals.arrival - (upcoming - ts_ns)
                err = (phase - (ts_ns - LEAD_NS) + ts_ns // 2) % ts_ns - ts_ns // 2
                sched.nudge(PLL_GAIN * err)
            if stop():
                end_reason = f"signal {stop_reason()}".strip()
                break
            step = core.step(now_ns=now, inbox=endpoint.receive_all())
            for data in step.outbox:
                endpoint.send(data)
            if core.started:
                if t0 is None:
                    t0 = now
                if not step.fresh:
                    idle += 1
                if j < capacity:
                    if step.fresh and core.rtt_ns >= 0:
                        rtts[n_rtt] = core.rtt_ns
                        n_rtt += 1
                    a["q_c"][j], a["dq_c"][j], a["q_rd"][j], a["tau_c"][j] = core.q_c, core.dq_c, core.q_rd, core.tau_c
                    a["x_ref"][j], a["x_c"][j] = core.x_ref, core.controller.x
                    d = core.q_c - core.q_rd
                    a["drift"][j] = math.sqrt(d.dot(d))
                    a["t"][j], a["t_clock"][j], a["beta"][j] = (now - t0) * 1e-9, now * 1e-9, port.coef
                    a["E2_in"][j], a["E2_out"][j], a["E2_diss"][j] = port.e_in, port.e_out, port.e_diss
                    a["S2"][j], a["W2"][j] = port.shortage, port.w
                    log.steps = j + 1
                j += 1
            sched.done()
            stream.due()  # in the slack before the next deadline
            told = tell_mismatch("cloud", core.rx, told)
            if status.due(now):  # once a second of the host clock, in the slack too
                status.write(now, _status(status, core, None if t0 is None else (now - t0) * 1e-9, j))
            k += 1
    finally:
        leave_loop()
        endpoint.close()
        status.close()
    summary = {
        **ident,
        "ended": end_reason,
        "cycles": k,
        "session_cycles": j,
        "loop": sched.stats(),
        "realtime": realtime,
        "packets": packets(endpoint, core.rx),
        "rtt_ms": rtt_ms(rtts[:n_rtt]),
        "session": {"established": core.started, "robot_sessions": core.rx.session_changes,
                    "robot_session_at_end": f"{core.robot_session:016x}" if core.robot_session else None},
        "idle_cycles": idle,  # session cycles without a fresh state
        "robot_link": {"lost": sum(e["event"] == "robot lost" for e in core.events),
                       "new_sessions": sum(e["event"] == "new session" for e in core.events),
                       "idle_at_end": core.idle, "events": core.events},
        **port_figures(port, 2),
    }
    write_outputs(out, log, summary, stream)
    return summary
