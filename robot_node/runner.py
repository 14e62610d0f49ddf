"""The robot node: the robot core and the MuJoCo plant behind a UDP socket, at 1 kHz on the wall clock.

A thin shell: the fixed-rate scheduler wakes it, it drains the socket, steps the plant and the core,
sends the state packet, and records the cycle. SIGINT/SIGTERM end the loop; the log and the summary
are always written; the log is also streamed to ``log.part`` every 100 cycles, so a kill -9 loses at most
the last 0.1 s. The robot's safety does not depend on the cloud: before a session and in safe mode
it applies local joint damping; a joint speed above ``robot.max_joint_speed_rad_s`` ends control for
the rest of the run (local damping, ``stable: false``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from common.config import Scenario
from common.envelope import Security, new_session_id
from common.node_report import (begin_loop, identity, packets, port_figures, rtt_ms, success_rate,
                                 tell_mismatch, write_outputs)
from common.runlog import RunLog
from common.realtime import leave_loop
from common.scheduler import FixedRateScheduler
from common.status import STATUS_NAME, StatusFile, share
from common.udp_endpoint import UdpEndpoint
from robot_node.core import RobotCore
from robot_node.plant import MujocoPlant

DEFAULT_CAPACITY_S = 600.0  # cycles kept in the log when no duration is given


def _status(status: StatusFile, core: RobotCore, x_r: np.ndarray, t_s: float, rtts: np.ndarray, n_rtt: int,
            cycles: int) -> dict:
    """This second's ``status.json``: the node time ``t_s`` [s], the tool position ``x_r`` [m] of this
    cycle, the median round trip of the last second's fresh commands ``rtt_ms`` [ms], the share of
    the last second's session cycles with a fresh command (``success``) and of its cycles in which
    the PC acted (``alpha_active``), alpha now [N·m·s/rad] and the core's state."""
    new = rtts[n_rtt - status.since("rtt", n_rtt):n_rtt]
    in_session = core.cycle - core.session_cycle if core.session_cycle >= 0 else 0
    return {"node": "robot", "t_s": t_s, "state": core.state, "x_r": x_r.tolist(),
            "rtt_ms": float(np.median(new)) * 1e-6 if new.size else None,
            "success": share(status.since("fresh", core.fresh_cycles), status.since("session", in_session)),
            "alpha": core.port.coef,
            "alpha_active": share(status.since("pc", core.port.active_steps), status.since("cycles", cycles))}


def run_robot(scenario: Scenario, *, bind: tuple[str, int], peer: tuple[str, int], duration_s: float | None,
              out: Path, security: Security, stop: Callable[[], bool], stop_reason: Callable[[], str] = lambda: "",
              rt_priority: int | None = 50, cpu: int | None = None) -> dict:
    """Run until ``duration_s`` [s] (None: until stopped); write ``out/log.npz`` and ``out/summary.json``.

    security: packet authentication; rt_priority: SCHED_FIFO priority to ask for (None: stay
    SCHED_OTHER); cpu: pin to this CPU.
    """
    plant = MujocoPlant.from_scenario(scenario)
    session_id = new_session_id()
    core = RobotCore.from_scenario(scenario, plant.damping, security, session_id)
    ts_ns = int(round(scenario.scenario.ts_s * 1e9))
    steps = int(round(duration_s / scenario.scenario.ts_s)) if duration_s else None
    capacity = steps or int(DEFAULT_CAPACITY_S / scenario.scenario.ts_s)
    log = RunLog(capacity, plant.n)
    a = log.arrays
    fresh = np.zeros(capacity, dtype=bool)
    rtts = np.zeros(capacity, dtype=np.int64)
    n_rtt = 0
    endpoint = UdpEndpoint(bind, peer)
    sched = FixedRateScheduler(ts_ns, capacity=capacity)  # enter_loop sets the spin
    speed_limit = scenario.robot.max_joint_speed_rad_s
    diverged = ""
    end_reason = "duration"
    port = core.port
    ident = identity("robot", scenario, security, session_id)
    status = StatusFile(out / STATUS_NAME)
    stream, realtime = begin_loop(out, log, ident, sched, rt_priority, cpu)
    told = False  # what differs from a misconfigured peer, said once on stderr
    t0 = None
    k = 0
    try:
        while steps is None or k < steps:
            now = sched.wait()
            if stop():
                end_reason = f"signal {stop_reason()}".strip()
                break
            if t0 is None:
                t0 = now
            inbox = endpoint.receive_all()
            plant.sense()
            q, dq = plant.q, plant.dq
            step = core.step(now_ns=now, inbox=inbox, q=q, dq=dq, tau_bounds=plant.torque_bounds())
            for data in step.outbox:
                endpoint.send(data)
            speed = math.sqrt(dq.dot(dq))
            if not diverged and not speed <= speed_limit:
                diverged = f"joint speed |dq_r| = {speed:.3g} rad/s > {speed_limit:g} at {(now - t0) * 1e-9:.3f} s"
            tau = -core.safe_damping * dq if diverged else step.tau
            x_r = plant.tool
            if k < capacity:
                a["x_r"][k] = x_r
            plant.apply(tau)
            if k < capacity:
                fresh[k] = step.fresh
                if step.fresh and core.rtt_ns >= 0:
                    rtts[n_rtt] = core.rtt_ns
                    n_rtt += 1
                a["q_r"][k], a["dq_r"][k], a["tau_d"][k], a["tau_r"][k] = q, dq, core.tau_d, tau
                log.scalars[k, :8] = ((now - t0) * 1e-9, now * 1e-9, port.coef, math.nan,
                                      port.e_in, port.e_out, port.e_diss, port.shortage)
                a["W1"][k] = port.w
                a["f_contact"][k] = plant.contact_force()
                log.steps = k + 1
            sched.done()
            stream.due()  # in the slack before the next deadline
            told = tell_mismatch("robot", core.rx, told)
            if status.due(now):  # once a second of the host clock, in the slack too
                status.write(now, _status(status, core, x_r, (now - t0) * 1e-9, rtts, n_rtt, k + 1))
            k += 1
    finally:
        leave_loop()
        endpoint.close()
        status.close()
    session = core.session_cycle
    summary = {
        **ident,
        "ended": end_reason,
        "cycles": k,
        "loop": sched.stats(),
        "realtime": realtime,
        "packets": packets(endpoint, core.rx),
        "rtt_ms": rtt_ms(rtts[:n_rtt]),
        "session": {"established": session >= 0, "start_cycle": session if session >= 0 else None,
                    "cloud_sessions": core.rx.session_changes,
                    "cloud_session_at_end": f"{core.cloud_session:016x}" if core.cloud_session else None},
        "command_success_rate": success_rate(fresh[max(session, 0):min(k, capacity)] if session >= 0
                                             else np.zeros(0, dtype=bool)),
        "safe_mode": core.safe_mode_summary(),
        "stable": not diverged,
        "diverged": diverged or None,
        **port_figures(port, 1),
        **plant.limit_figures(),
    }
    write_outputs(out, log, summary, stream)
    return summary
