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

import select
import time
from pathlib import Path
from typing import Callable


from cloud_node.core import CloudCore
from common.config.scenario import Scenario
from common.errors import ConfigError
from common.wire.envelope import Security, new_session_id
from common.runtime.histogram import Histogram
from common.runtime.node_report import LogWarning, begin_loop, cloud_figures, identity, log_figures, packets, rtt_ms, tell_mismatch
from common.runtime.realtime import leave_loop
from common.runtime.recorder import LogOptions
from common.runtime.scheduler import FixedRateScheduler
from common.runtime.status import STATUS_NAME, StatusFile, share
from common.wire.udp_endpoint import UdpEndpoint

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
              rt_priority: int | None = 50, cpu: int | None = None, log: LogOptions = LogOptions()) -> dict:
    """Run until ``duration_s`` [s] (None: until stopped); stream the log to ``out/log/`` and write
    ``out/summary.json`` (rewritten every 5 s while running).

    security: packet authentication; rt_priority: SCHED_FIFO priority to ask for (None: stay
    SCHED_OTHER); cpu: pin to this CPU; log: how the log is kept (every N-th session cycle, the chunk,
    a size limit past which logging stops, never control).
    """
    if scenario.teleop.enabled:
        raise ConfigError(f"scenario '{scenario.scenario.name}' is a tele-operation (teleop.enabled): its robot's "
                          "peer is an operator node (tdpa operator run), not a cloud")
    session_id = new_session_id()
    core = CloudCore.from_scenario(scenario, security, session_id)
    ts_ns = int(round(scenario.scenario.ts_s * 1e9))
    steps = int(round(duration_s / scenario.scenario.ts_s)) if duration_s else None
    rtts = Histogram()  # every round trip [ns]
    idle = 0
    endpoint = UdpEndpoint(bind, peer)
    arrivals = _ArrivalSleep(endpoint.sock)
    sched = FixedRateScheduler(ts_ns, sleep=arrivals)
    port = core.port
    end_reason = "duration"
    ident = identity("cloud", scenario, security, session_id)
    status = StatusFile(out / STATUS_NAME)
    recorder, live, realtime = begin_loop(out, core.n, ident, sched, rt_priority, cpu, log)
    log_warning = LogWarning("cloud")
    told = False  # what differs from a misconfigured peer, said once on stderr
    t0 = None
    k = 0  # cycles since this process started
    j = 0  # cycles since the session started: the run's duration and the log count these

    def summary(end_reason: str) -> dict:
        """The summary so far (every figure over the whole run)."""
        return {
            **ident,
            "ended": end_reason,
            "cycles": k,
            "session_cycles": j,
            "loop": sched.stats(),
            "realtime": realtime,
            "packets": packets(endpoint, core.rx),
            "rtt_ms": rtt_ms(rtts),
            "session": {"established": core.started, "robot_sessions": core.rx.session_changes,
                        "robot_session_at_end": f"{core.robot_session:016x}" if core.robot_session else None},
            "idle_cycles": idle,  # session cycles without a fresh state
            "log": log_figures(recorder),
            **cloud_figures(port, core.link_summary()),
        }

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
                if step.fresh and core.link.rtt_ns >= 0:
                    rtts.record(core.link.rtt_ns)
                recorder.row((now - t0) * 1e-9, now * 1e-9, step.record)
                j += 1
            sched.done()
            k += 1
            recorder.due()  # in the slack before the next deadline
            log_warning.check(recorder)
            told = tell_mismatch("cloud", core.rx, told)
            if status.due(now):  # once a second of the host clock, in the slack too
                status.write(now, _status(status, core, None if t0 is None else (now - t0) * 1e-9, j))
            elif live.due(now):  # every few seconds, in another cycle's slack
                live.write(now, summary(end_reason))
    finally:
        leave_loop()
        endpoint.close()
        status.close()
        recorder.close()
    final = summary(end_reason)
    live.close(final)
    return final
