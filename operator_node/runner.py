"""The operator node: the operator station (master device, simulated human, operator core) behind a UDP
socket at 1 kHz on the wall clock, with a control socket for mode requests (``tdpa operator switch``).

The same thin shell as the other nodes: scheduler, drain, step, send, record. The master is stepped
from the first cycle (damped until the slave answers); the station's time, the human's script, the
scripted mode requests, the duration and the log count from the session's start (the first slave
packet), as the cloud's do, so a script means the same in lockstep and in a real run. An operator that
sees no slave for the whole duration gives up.

Control socket (``--control HOST:PORT``): a datagram ``autonomous`` or ``teleop`` is a mode request,
acted on in the next cycle's slack; the reply is one JSON line ``{"ok": true, "mode", "epoch", "t_s",
"cycle"}`` or ``{"ok": false, "error"}``. A request while the link is down is kept: every packet
carries it, and the slave acts on it when the link returns.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

from common.config.scenario import Scenario
from common.control.mode import Mode
from common.errors import ConfigError
from common.runtime.histogram import Histogram
from common.runtime.node_report import LogWarning, begin_loop, identity, log_figures, packets, port_figures, rtt_ms, \
    tell_mismatch
from common.runtime.realtime import leave_loop
from common.runtime.recorder import LogOptions
from common.runtime.records import TELEOP_FIELDS
from common.runtime.scheduler import FixedRateScheduler
from common.runtime.status import STATUS_NAME, StatusFile
from common.wire.envelope import Security, new_session_id
from common.wire.udp_endpoint import UdpEndpoint, bind_udp
from operator_node.station import OperatorStation

MODES = tuple(m.value for m in Mode)


class ControlSocket:
    """The operator's mode-request socket, bound to ``bind``; non-blocking, polled once a cycle."""

    def __init__(self, bind: tuple[str, int]) -> None:
        self.sock = bind_udp(bind, "--control")
        self.requests = 0

    def poll(self, station: OperatorStation, t_s: float) -> None:
        """Take every waiting request, act on it and answer its sender."""
        while True:
            try:
                data, sender = self.sock.recvfrom(256)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. an ICMP error of an earlier reply
                continue
            word = data.decode(errors="replace").strip()
            if word not in MODES:
                reply = {"ok": False, "error": f"'{word[:40]}' is not a mode; send one of: {', '.join(MODES)}"}
            else:
                self.requests += 1
                new = station.request(word, t_s)
                core = station.core
                reply = {"ok": True, "mode": word, "epoch": core.requester.epoch, "new": new, "t_s": t_s,
                         "cycle": core.cycle, "acked_mode": core.mode.value}
            try:
                self.sock.sendto(json.dumps(reply).encode(), sender)
            except OSError:
                pass

    def close(self) -> None:
        self.sock.close()


def _status(station: OperatorStation, t_s: float | None) -> dict:
    core = station.core
    return {"node": "operator", "t_s": t_s, "state": core.state, "mode": core.mode.value,
            "mode_req": core.requester.mode_req.value, "epoch": core.requester.epoch, "alpha": core.port.coef}


def run_operator(scenario: Scenario, *, bind: tuple[str, int], peer: tuple[str, int], duration_s: float | None,
                 out: Path, security: Security, stop: Callable[[], bool], stop_reason: Callable[[], str] = lambda: "",
                 control: tuple[str, int] | None = None, rt_priority: int | None = 55, cpu: int | None = None,
                 log: LogOptions = LogOptions()) -> dict:
    """Run until ``duration_s`` [s] of the session (None: until stopped); stream the log to ``out/log/``
    and write ``out/summary.json``. ``control``: where to listen for mode requests (None: none)."""
    if not scenario.teleop.enabled:
        raise ConfigError(f"scenario '{scenario.scenario.name}' is not a tele-operation (teleop.enabled is false); "
                          "the operator node runs only those")
    session_id = new_session_id()
    station = OperatorStation(scenario, security, session_id)
    core = station.core
    n = core.n
    ts_ns = int(round(scenario.scenario.ts_s * 1e9))
    steps = int(round(duration_s / scenario.scenario.ts_s)) if duration_s else None
    rtts = Histogram()
    endpoint = UdpEndpoint(bind, peer)
    ctl = ControlSocket(control) if control else None
    sched = FixedRateScheduler(ts_ns)
    end_reason = "duration"
    ident = identity("operator", scenario, security, session_id)
    status = StatusFile(out / STATUS_NAME)
    recorder, live, realtime = begin_loop(out, n, ident, sched, rt_priority, cpu, log, TELEOP_FIELDS)
    log_warning = LogWarning("operator")
    told = False
    t0 = None
    k = 0
    j = 0
    ts = scenario.scenario.ts_s

    def summary(end_reason: str) -> dict:
        req = core.requester
        return {
            **ident,
            "topology": "teleop",
            "ended": end_reason,
            "cycles": k,
            "session_cycles": j,
            "loop": sched.stats(),
            "realtime": realtime,
            "packets": packets(endpoint, core.rx),
            "rtt_ms": rtt_ms(rtts),
            "session": {"established": t0 is not None, "slave_sessions": core.rx.session_changes},
            "session_start_cycle": core.session_cycle if core.session_cycle >= 0 else None,
            # this process's cycles; its log's rows start at session_start_cycle
            "modes": [{"mode": s.mode.value, "epoch": s.epoch, "forced": s.forced, "req_cycle": s.t_req,
                       "ack_cycle": s.t_ack} for s in req.switches],
            "control_requests": ctl.requests if ctl else 0,
            "bad_acks": core.bad_acks,
            "link_events": core.events,
            "log": log_figures(recorder),
            **station.figures(),
            **port_figures(core.port, 1),
        }

    try:
        while True:
            if steps is not None and (j >= steps or (t0 is None and k >= steps)):
                end_reason = "duration" if t0 is not None else "no slave within the duration"
                break
            now = sched.wait()
            if stop():
                end_reason = f"signal {stop_reason()}".strip()
                break
            t_s = j * ts  # the session's time: the script's clock
            step = station.step(t_s, now, endpoint.receive_all())
            for data in step.outbox:
                endpoint.send(data)
            if t0 is None and core.session_cycle >= 0:
                t0 = now
            if t0 is not None:
                if core.link.rtt_ns >= 0 and core.link.since_fresh == 0:
                    rtts.record(core.link.rtt_ns)
                recorder.row(t_s, now * 1e-9, step.record)
                j += 1
            sched.done()
            k += 1
            recorder.due()
            log_warning.check(recorder)
            told = tell_mismatch("operator", core.rx, told)
            if ctl is not None:
                ctl.poll(station, t_s)
            if status.due(now):
                status.write(now, _status(station, None if t0 is None else t_s))
            elif live.due(now):
                live.write(now, summary(end_reason))
    finally:
        leave_loop()
        endpoint.close()
        if ctl is not None:
            ctl.close()
        status.close()
        recorder.close()
    final = summary(end_reason)
    live.close(final)
    return final
