"""The lockstep simulator of the tele-operation topology (docs/SHARED_CONTROL.md): the operator station (master
device, human, operator core) and the slave station (arm, slave core) stepped on virtual time through
virtual channels carrying the encoded bytes, as tdpa/lockstep.py does for the cloud topology.
Deterministic for a given seed. ``up`` carries slave -> operator, ``down`` operator -> slave. The operator
station's time (the human's script, the scripted requests) counts from its session's start, the first
slave packet, as in the operator node; the summary's times are the simulation's.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
import math
import time
from typing import Any, Callable

import numpy as np

from common.config.scenario import Scenario
from common.control.replay import RECORDING_FILE
from common.errors import ConfigError
from common.runtime.node_report import SuccessRate, robot_figures
from common.runtime.recorder import LogOptions
from common.runtime.records import TELEOP_FIELDS, PlantRecord
from common.runtime.runlog import LOG_DIR, chunks
from common.runtime.summary import PASSIVITY_TOL_J, write_summary
from common.wire.envelope import lockstep_security
from netem.link import LinkModel
from operator_node.station import OperatorStation
from robot_node.slave import SlaveCore
from tdpa.teleop_report import lockstep_modes, teleop_figures


def simulate_teleop(scenario: Scenario, *, up: LinkModel | None = None, down: LinkModel | None = None,
                    out_dir: Path | None = None, record: bool = True, log: LogOptions = LogOptions(),
                    on_step: Callable[[int, SlaveCore, OperatorStation], None] | None = None):
    """Run the tele-operation ``scenario`` to its end or to divergence; arguments as tdpa.lockstep.simulate's.
    Returns a :class:`tdpa.lockstep.SimResult` (``robots``: the slave core; ``clouds``: the operator station)."""
    from tdpa.lockstep import SimResult, check_timestep, lockstep_arm, packets_of, run_recorder, virtual_channels

    if scenario.faults:
        raise ConfigError("[[faults]] are not supported in the tele-operation topology yet")
    sc = scenario.scenario
    ts, seed = sc.ts_s, sc.seed
    plant, observer = lockstep_arm(scenario)
    security = lockstep_security(seed)
    slave = SlaveCore.from_scenario(scenario, security, session=1)
    if slave.n != plant.n:
        raise ConfigError(f"MuJoCo sees {plant.n} joints, Pinocchio {slave.n}")
    station = OperatorStation(scenario, security, session=2, n_dof=plant.n)
    check_timestep(station.plant, ts, "master model")
    up_ch, down_ch = virtual_channels(scenario, up, down)
    steps = sc.steps
    recorder = run_recorder(plant.n, steps, out_dir, log, TELEOP_FIELDS) if record else None
    success = SuccessRate()
    speed_limit = scenario.robot.max_joint_speed_rad_s
    raw = scenario.teleop.channel == "raw-positions"
    ts_ns = int(round(ts * 1e9))
    diverged = ""
    tau_int = np.zeros(plant.n)
    to_master = {"teleop": 0.0, "autonomous": 0.0}  # ∫ tau_m·dq_m: what the channel gave the master, per mode [J]
    wall0 = time.perf_counter()
    k = 0
    for k in range(steps):
        now, t = k * ts_ns, k * ts
        plant.sense()
        q, dq = plant.q, plant.dq
        tau_hat = observer.estimate(q, dq, plant.applied)  # from the torque that brought the arm here
        master = station.plant.data
        for who, speed, pos in (("slave", math.sqrt(dq.dot(dq)), q), ("master", float(np.linalg.norm(master.qvel)),
                                                                      master.qpos)):
            if not (speed <= speed_limit and math.isfinite(float(np.dot(pos, pos)))):
                diverged = (f"{who} joint speed {speed:.3g} rad/s > {speed_limit:g}" if speed > speed_limit
                            else f"non-finite {who} state")
        if diverged:
            break
        ss = slave.step(now_ns=now, inbox=down_ch.receive(now), q=q, dq=dq, tau_int=tau_int, tau_ext_hat=tau_hat,
                        comp=observer.compensation())
        for data in ss.outbox:
            up_ch.send(now, data)
        if slave.session_cycle >= 0:
            success.add(ss.fresh)
        # the station's time counts from its session's start, as the operator node's does (operator_node/runner.py)
        start = station.core.session_cycle
        st = station.step((k - start) * ts if start >= 0 else 0.0, now, up_ch.receive(now))
        for data in st.outbox:
            down_ch.send(now, data)
        x = plant.tool if record else None
        plant.apply(ss.tau)
        tau_int = plant.interaction_torque()
        to_master[station.core.mode.value] += ts * float(st.record.tau_m @ st.record.dq_m)
        if recorder is None:
            continue
        e_obs = math.nan if raw else slave.port.energy + station.core.port.energy  # raw: no ports to observe
        recorder.row(t, t, PlantRecord.of(plant, q, dq, ss.tau, x, tau_hat), ss.record, st.record, E_obs=e_obs)
        recorder.due()
        if on_step is not None:
            on_step(k, slave, station)
    wall = time.perf_counter() - wall0
    steps_run = k if diverged else (k + 1 if steps else 0)
    sim_time = steps_run * ts
    core = station.core
    modes = lockstep_modes(core.requester, slave.follower, ts)
    figures: dict[str, Any] = {"modes": modes}
    arrays: dict[str, np.ndarray] = {}
    if recorder is not None:
        recorder.close()
        arrays = recorder.arrays()
        figures = teleop_figures(chunks(arrays), modes, ts)
    if raw:  # no observer: the channel is passive only if it gave the master no more than the slave put in (0)
        figures["passivity_ok"] = to_master["autonomous"] <= PASSIVITY_TOL_J
    summary: dict[str, Any] = {
        "scenario": sc.name,
        "variant": "raw-positions" if raw else scenario.variant,
        "topology": "teleop",
        "seed": seed,
        "steps": steps_run,
        "sim_time_s": sim_time,
        "wall_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else float("inf"),
        **figures,
        "stable": not diverged,
        "diverged": diverged or None,
        "passivity_tol_J": PASSIVITY_TOL_J,
        "slave_terminal_J": {**slave.terminal_J, "peak_phase": slave.terminal_peak_J},
        "master_received_J": to_master,
        "robot": {**robot_figures(slave.port, slave.safe_mode_summary(), success, plant.limit_figures()),
                  "recording_rows": slave.saved.rows, "tracker": {"name": scenario.teleop.tracker.name,
                                                                    **slave.tracker.figures()}},
        "operator": {**station.figures(), "link_events": core.events},
        "packets": packets_of(up_ch, down_ch, [core], [slave]),
        "config": {"tdpa": asdict(scenario.tdpa), "teleop": asdict(scenario.teleop), "netem": asdict(scenario.netem)},
    }
    result = SimResult(summary, arrays, robots=[slave], clouds=[station])
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        result.out_dir = out_dir
        files = [out_dir / LOG_DIR, write_summary(out_dir / "summary.json", summary)]
        if slave.saved.rows:
            files.append(slave.saved.save(out_dir / RECORDING_FILE))
        result.files = files
    return result
