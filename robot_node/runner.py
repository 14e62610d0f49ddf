"""The robot node: the robot core and the MuJoCo plant behind a UDP socket, at 1 kHz on the wall clock.

A thin shell: the fixed-rate scheduler wakes it, it drains the socket, steps the plant and the core,
sends the state packet, and records the cycle. SIGINT/SIGTERM end the loop; the log and the summary
are always written. The log streams to ``out/log/`` every 100 cycles in bounded memory, so a kill -9
loses at most the last 0.1 s and a run may last any time; the summary is rewritten every 5 s. The
robot's safety does not depend on the cloud: before a session and in safe mode it applies local
joint damping; a joint speed above ``robot.max_joint_speed_rad_s`` ends control for
the rest of the run (local damping, ``stable: false``).

In a tele-operation scenario (``teleop.enabled``) the node is the slave station (robot_node/slave.py): the
operator node takes the cloud's place, the log has the tele-operation schema, and the recording of each
tele-operation streams to ``out/recording.part/log/`` as the log does and is saved as ``out/recording.npz``
when the slave switches to autonomous mode, and at the end.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from common.config.scenario import Scenario
from common.wire.envelope import Security, new_session_id
from common.runtime.histogram import Histogram
from common.runtime.node_report import (LogWarning, SuccessRate, begin_loop, identity, log_figures, packets,
                                         robot_figures, rtt_ms, tell_mismatch)
from common.runtime.records import FIELDS, TELEOP_FIELDS, PlantRecord
from common.runtime.realtime import leave_loop
from common.runtime.recorder import LogOptions, Recorder
from common.runtime.scheduler import FixedRateScheduler
from common.runtime.status import STATUS_NAME, StatusFile, share
from common.wire.udp_endpoint import UdpEndpoint
from common.control.mode import Transition
from common.control.replay import RECORDING_FIELDS, RECORDING_FILE, RECORDING_PART
from robot_node.core import RobotCore
from robot_node.slave import SlaveCore
from common.physics.mujoco_plant import MujocoPlant


def _status(status: StatusFile, core: RobotCore | SlaveCore, x_r: np.ndarray, t_s: float, rtts: list[int],
            cycles: int) -> dict:
    """This second's ``status.json``: the node time ``t_s`` [s], the tool position ``x_r`` [m] of this
    cycle, the median round trip of the last second's fresh commands ``rtts`` [ns] in ``rtt_ms`` [ms],
    the share of the last second's session cycles with a fresh command (``success``) and of its cycles
    in which the PC acted (``alpha_active``), alpha now [N·m·s/rad], the core's state and a slave's mode."""
    new = np.asarray(rtts)
    in_session = core.cycle - core.session_cycle if core.session_cycle >= 0 else 0
    return {"node": "robot", "t_s": t_s, "state": core.state, "x_r": x_r.tolist(),
            "rtt_ms": float(np.median(new)) * 1e-6 if new.size else None,
            "success": share(status.since("fresh", core.link.fresh_cycles), status.since("session", in_session)),
            "alpha": core.port.coef,
            "alpha_active": share(status.since("pc", core.port.active_steps), status.since("cycles", cycles)),
            **({"mode": core.mode.value} if isinstance(core, SlaveCore) else {})}


def run_robot(scenario: Scenario, *, bind: tuple[str, int], peer: tuple[str, int], duration_s: float | None,
              out: Path, security: Security, stop: Callable[[], bool], stop_reason: Callable[[], str] = lambda: "",
              rt_priority: int | None = 50, cpu: int | None = None, log: LogOptions = LogOptions()) -> dict:
    """Run until ``duration_s`` [s] (None: until stopped); write ``out/log/`` and ``out/summary.json``.

    security: packet authentication; rt_priority: SCHED_FIFO priority to ask for (None: stay
    SCHED_OTHER); cpu: pin to this CPU; log: how the log is kept (every N-th cycle, the chunk, a size
    limit past which logging stops, never control).
    """
    plant = MujocoPlant.from_scenario(scenario)
    observer = scenario.observer.build(scenario.observer_arm(), scenario.scenario.ts_s)
    session_id = new_session_id()
    teleop = scenario.teleop.enabled  # the slave station of a tele-operation (robot_node/slave.py)
    core = (SlaveCore.from_scenario(scenario, security, session_id) if teleop
            else RobotCore.from_scenario(scenario, plant.damping, security, session_id))
    ts_ns = int(round(scenario.scenario.ts_s * 1e9))
    steps = int(round(duration_s / scenario.scenario.ts_s)) if duration_s else None
    success = SuccessRate()  # over the session's cycles
    rtts = Histogram()  # every round trip [ns]
    recent: list[int] = []  # this second's round trips [ns], for the status
    endpoint = UdpEndpoint(bind, peer)
    sched = FixedRateScheduler(ts_ns)  # enter_loop sets the spin
    speed_limit = scenario.robot.max_joint_speed_rad_s
    diverged = ""
    end_reason = "duration"
    port = core.port
    ident = identity("robot", scenario, security, session_id)
    status = StatusFile(out / STATUS_NAME)
    recorder, live, realtime = begin_loop(out, plant.n, ident, sched, rt_priority, cpu, log,
                                          TELEOP_FIELDS if teleop else FIELDS)
    tau_int = np.zeros(plant.n)  # the arm's interaction torque of the last step [N·m]
    # the current tele-operation's recording, streamed as the log is (a kill -9 loses at most a chunk)
    part_log = LogOptions(chunk_rows=log.chunk_rows)  # every row, whatever --log-every keeps of the log
    part = Recorder(plant.n, folder=out / RECORDING_PART, options=part_log, fields=RECORDING_FIELDS) if teleop else None
    log_warning = LogWarning("robot")
    told = False  # what differs from a misconfigured peer, said once on stderr
    t0 = None
    k = 0

    def summary(end_reason: str) -> dict:
        """The summary so far (every figure over the whole run)."""
        session = core.session_cycle
        peer = "operator" if teleop else "cloud"
        extra = {"topology": "teleop", "modes": [{"transition": sw.transition.value, "epoch": sw.epoch, "cycle": sw.t,
                                                  "forced": sw.forced} for sw in core.follower.switches],
                 "recording_rows": core.saved.rows,
                 "tracker": {"name": scenario.teleop.tracker.name, **core.tracker.figures()},
                 "slave_terminal_J": {**core.terminal_J, "peak_phase": core.terminal_peak_J}} if teleop else {}
        return {
            **ident,
            **extra,
            "ended": end_reason,
            "cycles": k,
            "loop": sched.stats(),
            "realtime": realtime,
            "packets": packets(endpoint, core.rx),
            "rtt_ms": rtt_ms(rtts),
            "session": {"established": session >= 0, "start_cycle": session if session >= 0 else None,
                        f"{peer}_sessions": core.rx.session_changes,
                        f"{peer}_session_at_end": f"{core.rx.peer_session:016x}" if core.rx.peer_session else None},
            "stable": not diverged,
            "diverged": diverged or None,
            "log": log_figures(recorder),
            **robot_figures(port, core.safe_mode_summary(), success, plant.limit_figures()),
        }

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
            tau_hat = observer.estimate(q, dq, plant.applied)  # from the torque that brought the arm here
            if teleop:
                step = core.step(now_ns=now, inbox=inbox, q=q, dq=dq, tau_int=tau_int, tau_ext_hat=tau_hat,
                                 comp=observer.compensation())
            else:
                step = core.step(now_ns=now, inbox=inbox, q=q, dq=dq, tau_bounds=plant.bounds(core.bounds))
            for data in step.outbox:
                endpoint.send(data)
            speed = math.sqrt(dq.dot(dq))
            if not diverged and not speed <= speed_limit:
                diverged = f"joint speed |dq_r| = {speed:.3g} rad/s > {speed_limit:g} at {(now - t0) * 1e-9:.3f} s"
            tau = -core.safe_damping * dq if diverged else step.tau
            x_r = plant.tool  # at q_r,k, before the step
            plant.apply(tau)
            if teleop:
                if core.recorded:
                    part.row((now - t0) * 1e-9, now * 1e-9, q=q, dq=dq, tau_int=step.record.tau_int)
                tau_int = plant.interaction_torque()
            recorder.row((now - t0) * 1e-9, now * 1e-9, PlantRecord.of(plant, q, dq, tau, x_r, tau_hat),
                         step.record)
            if core.session_cycle >= 0:
                success.add(step.fresh)
            if step.fresh and core.link.rtt_ns >= 0:
                rtts.record(core.link.rtt_ns)
                recent.append(core.link.rtt_ns)
            sched.done()
            k += 1
            recorder.due()  # in the slack before the next deadline
            log_warning.check(recorder)
            told = tell_mismatch("robot", core.rx, told)
            if teleop:
                part.due()
                if step.transition is Transition.T_TO_A and core.replayed is not None:
                    core.replayed.save(out / RECORDING_FILE)  # the tele-operation just ended, in the slack
                elif step.transition is Transition.A_TO_T:  # a new tele-operation: a new recording
                    part.close()
                    part = Recorder(plant.n, folder=out / RECORDING_PART, options=part_log, fields=RECORDING_FIELDS)
            if status.due(now):  # once a second of the host clock, in the slack too
                status.write(now, _status(status, core, x_r, (now - t0) * 1e-9, recent, k))
                recent.clear()
            elif live.due(now):  # every few seconds, in another cycle's slack
                live.write(now, summary(end_reason))
    finally:
        leave_loop()
        endpoint.close()
        status.close()
        recorder.close()
        if part is not None:
            part.close()
    if teleop and core.saved.rows:
        core.saved.save(out / RECORDING_FILE)
    final = summary(end_reason)
    live.close(final)
    return final
