"""The lockstep loop of an identification run ([excitation], docs/FUZZY.md): the plant and the robot node's
excitation core (robot_node/excitation.py) stepped on virtual time, with no cloud and no network, and the run's
known push (``qfrc_applied``) on the arm. The log (common.runtime.records.EXCITE_FIELDS) holds what
``tdpa identify`` reads: the joints, the torque applied after the limits, the contact torque and the push.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable

import numpy as np

from common.config.excitation import ExcitationSection
from common.config.scenario import Scenario
from common.errors import ConfigError
from common.physics.mujoco_plant import MujocoPlant
from common.runtime.recorder import LogOptions
from common.runtime.records import EXCITE_FIELDS, ExciteRecord, PlantRecord
from common.runtime.runlog import LOG_DIR
from common.runtime.summary import write_summary
from robot_node.excitation import ExcitationCore


def push_at(cfg: ExcitationSection, amplitude: np.ndarray, t_s: float) -> np.ndarray:
    """The known external torque [N·m], shape (n,), at ``t_s`` [s]: none, a step or a sine (``cfg.push``)."""
    if cfg.push == "none" or t_s < cfg.push_start_s:
        return np.zeros_like(amplitude)
    if cfg.push == "step":
        return amplitude
    return amplitude * math.sin(2.0 * math.pi * cfg.push_hz * (t_s - cfg.push_start_s))


VARPI_RAD = 0.01  # [rad] the ball a step response is timed into, when the tracker has no ϖ of its own


def _varpi(core: ExcitationCore) -> float:
    """The ϖ of the core's tracker (an NFTSM's), else :data:`VARPI_RAD`."""
    return float(getattr(getattr(core.tracker, "cfg", None), "varpi", VARPI_RAD))


class StepSettling:
    """The times [s] after a target step at ``at_s`` [s] at which the error's largest joint first comes within
    ``varpi`` [rad] (``sliding_time_s``) and within ϖ/10 (``varpi_tenth_time_s``); None where it never does."""

    def __init__(self, at_s: float, varpi: float) -> None:
        self.at_s = at_s
        self.varpi = varpi
        self.reach: float | None = None
        self.tenth: float | None = None

    def sample(self, t_s: float, err: float) -> None:
        if t_s < self.at_s:
            return
        if self.reach is None and err <= self.varpi:
            self.reach = t_s - self.at_s
        if self.reach is not None and self.tenth is None and err <= self.varpi / 10.0:
            self.tenth = t_s - self.at_s

    def figures(self) -> dict[str, Any]:
        return {"varpi_rad": self.varpi, "sliding_time_s": self.reach, "varpi_tenth_time_s": self.tenth}


def simulate_excitation(scenario: Scenario, *, out_dir: Path | None = None, record: bool = True,
                        log: LogOptions = LogOptions(),
                        on_step: Callable[[int, ExcitationCore, MujocoPlant], None] | None = None):
    """Run the identification ``scenario`` to its end or to divergence; arguments as tdpa.lockstep.simulate's.
    Returns a :class:`tdpa.lockstep.SimResult` (no robot or cloud cores)."""
    from tdpa.lockstep import SimResult, lockstep_arm, run_recorder

    if scenario.faults:
        raise ConfigError("[[faults]] have no network to act on in an identification run ([excitation])")
    sc, cfg = scenario.scenario, scenario.excitation
    ts = sc.ts_s
    plant, observer = lockstep_arm(scenario)
    q0 = plant.q.copy()
    core = ExcitationCore.from_scenario(scenario, q0)
    amplitude = cfg.per_joint("push_nm", plant.n)
    steps = sc.steps
    recorder = run_recorder(plant.n, steps, out_dir, log, EXCITE_FIELDS) if record else None
    speed_limit = scenario.robot.max_joint_speed_rad_s
    err2 = np.zeros(plant.n)  # Σ (q* - q)² [rad²]
    obs2 = np.zeros(plant.n)  # Σ (τ̂ - τ_ext)² [N²·m²], τ_ext: the push and the contact torque of the step before
    tau_ext = np.zeros(plant.n)
    contact_steps = 0
    settle = StepSettling(cfg.step_at_s, _varpi(core)) if cfg.trajectory == "step" else None
    diverged = ""
    wall0 = time.perf_counter()
    k = 0
    for k in range(steps):
        t = k * ts
        plant.sense()
        q, dq = plant.q, plant.dq
        tau_hat = observer.estimate(q, dq, plant.applied)  # from the torque that brought the arm here
        obs2 += (tau_hat - tau_ext) ** 2
        speed = math.sqrt(dq.dot(dq))
        if not (speed <= speed_limit and math.isfinite(float(q.dot(q)))):
            diverged = f"joint speed {speed:.3g} rad/s > {speed_limit:g}" if speed > speed_limit else "non-finite state"
            break
        step = core.step(t_s=t, q=q, dq=dq, tau_ext_hat=tau_hat, comp=observer.compensation())
        if settle is not None:
            settle.sample(t, np.abs(step.q_target - q).max())
        push = push_at(cfg, amplitude, t)
        plant.push(push)
        x = plant.tool if record else None
        plant.apply(step.tau)
        err2 += (step.q_target - q) ** 2
        contact = plant.contact_torque()
        contact_steps += bool(contact.any())
        tau_ext = push + contact
        if recorder is not None:
            recorder.row(t, t, PlantRecord.of(plant, q, dq, step.tau, x, tau_hat),
                         ExciteRecord(step.q_target, step.dq_target, push), E_obs=math.nan)
            recorder.due()
        if on_step is not None:
            on_step(k, core, plant)
    wall = time.perf_counter() - wall0
    steps_run = k if diverged else (k + 1 if steps else 0)
    arrays: dict[str, np.ndarray] = {}
    if recorder is not None:
        recorder.close()
        arrays = recorder.arrays()
    summary: dict[str, Any] = {
        "scenario": sc.name,
        "variant": "excitation",
        "topology": "excite",
        "seed": sc.seed,
        "steps": steps_run,
        "sim_time_s": steps_run * ts,
        "wall_s": wall,
        "realtime_factor": steps_run * ts / wall if wall > 0 else float("inf"),
        "stable": not diverged,
        "diverged": diverged or None,
        "model": str(scenario.model_path()),  # what tdpa identify fits and compares with
        "tracking_rms_rad": np.sqrt(err2 / max(steps_run, 1)).tolist(),
        "contact_steps": contact_steps,
        # the observer's estimate against the external torque (push and contact) it estimates; NaN without one
        "observer": {"name": scenario.observer.name, "rms_error_nm": np.sqrt(obs2 / max(steps_run, 1)).tolist()},
        "robot": plant.limit_figures(),
        "excitation": asdict(cfg),
    }
    if settle is not None:
        summary.update(settle.figures())
        bound = getattr(core.tracker, "sliding_time_bound_s", None)
        if bound is not None:  # the bound of (67)-(68) at the start pose's largest inertia
            from common.control.dynamics import RigidBodyDynamics

            M = RigidBodyDynamics(scenario.model_path()).terms(q0, np.zeros(plant.n), np.zeros(plant.n))[0]
            summary["sliding_time_bound_s"] = bound(float(np.linalg.eigvalsh(M).max()))
    result = SimResult(summary, arrays)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        result.out_dir = out_dir
        result.files = [out_dir / LOG_DIR, write_summary(out_dir / "summary.json", summary)]
    return result
