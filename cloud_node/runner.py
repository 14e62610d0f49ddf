"""The cloud node: the cloud core behind a UDP socket, at 1 kHz on the wall clock.

The same thin shell as the robot's: scheduler, drain, step, send, record. Before the first state
packet the cloud idles (sends nothing); cycles without a fresh state are counted as idle.
"""

from __future__ import annotations

import gc
import math
from pathlib import Path
from typing import Callable

import numpy as np

from cloud_node.core import CloudCore
from common.config import Scenario
from common.node_report import packets, rtt_ms
from common.runlog import RunLog
from common.scheduler import FixedRateScheduler
from common.summary import PASSIVITY_TOL_J, write_summary
from common.udp_endpoint import UdpEndpoint

DEFAULT_CAPACITY_S = 600.0


def run_cloud(scenario: Scenario, *, bind: tuple[str, int], peer: tuple[str, int], duration_s: float | None,
              out: Path, stop: Callable[[], bool], stop_reason: Callable[[], str] = lambda: "") -> dict:
    """Run until ``duration_s`` [s] (None: until stopped); write ``out/log.npz`` and ``out/summary.json``."""
    core = CloudCore.from_scenario(scenario)
    ts_ns = int(round(scenario.scenario.ts_s * 1e9))
    steps = int(round(duration_s / scenario.scenario.ts_s)) if duration_s else None
    capacity = steps or int(DEFAULT_CAPACITY_S / scenario.scenario.ts_s)
    log = RunLog(capacity, core.n)
    a = log.arrays
    rtts = np.zeros(capacity, dtype=np.int64)
    n_rtt = idle = 0
    endpoint = UdpEndpoint(bind, peer)
    sched = FixedRateScheduler(ts_ns, capacity=capacity)
    port = core.port
    end_reason = "duration"
    gc.collect()
    gc.freeze()
    sched.start()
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
            fresh_before = core.rx.counters.fresh
            step = core.step(now_ns=now, inbox=endpoint.receive_all())
            for data in step.outbox:
                endpoint.send(data)
            got = core.rx.counters.fresh > fresh_before
            if not got:
                idle += 1
            if k < capacity:
                if got and core.rtt_ns >= 0:
                    rtts[n_rtt] = core.rtt_ns
                    n_rtt += 1
                if core.started:
                    a["q_c"][k], a["dq_c"][k], a["q_rd"][k], a["tau_c"][k] = core.q_c, core.dq_c, core.q_rd, core.tau_c
                    a["x_ref"][k], a["x_c"][k] = core.x_ref, core.controller.x
                    d = core.q_c - core.q_rd
                    a["drift"][k] = math.sqrt(d.dot(d))
                a["t"][k], a["t_clock"][k], a["beta"][k] = (now - t0) * 1e-9, now * 1e-9, port.coef
                a["E2_in"][k], a["E2_out"][k], a["E2_diss"][k] = port.e_in, port.e_out, port.e_diss
                a["S2"][k], a["W2"][k] = port.shortage, port.w
                log.steps = k + 1
            sched.done()
            k += 1
    finally:
        endpoint.close()
    summary = {
        "node": "cloud",
        "scenario": scenario.scenario.name,
        "variant": scenario.variant,
        "ended": end_reason,
        "cycles": k,
        "loop": sched.stats(),
        "packets": packets(endpoint, core.rx),
        "rtt_ms": rtt_ms(rtts[:n_rtt]),
        "session": {"established": core.started},
        "idle_cycles": idle,
        "robot_link": {"lost": sum(e["event"] == "robot lost" for e in core.events),
                       "idle_at_end": core.idle, "events": core.events},
        "passivity_ok": port.w_min >= -PASSIVITY_TOL_J,
        "w2_min_J": port.w_min,
        "beta_max": port.coef_max,
        "pc_active_steps": port.active_steps,
    }
    out.mkdir(parents=True, exist_ok=True)
    log.save(out / "log.npz")
    write_summary(out / "summary.json", summary)
    return summary
