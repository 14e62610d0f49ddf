"""The tele-operation figures of a run (docs/SUMMARIES.md, "Tele-operation"), from its log (both stations'
fields, as lockstep writes them and the merge of a real run's two logs gives them) and the mode switches.

* ``modes``: each switch, ``{mode, epoch, t_req, t_slave, t_ack, forced}`` [s] (None where it did not happen);
* ``switch_error_rad``: per slave switch, the peak |q_ref - q_s| in the ``SWITCH_WINDOW_S`` after it, and
  ``switch_error_max_rad``;
* ``switch_limited_steps``: per slave switch, the steps within ``SWITCH_WINDOW_S`` either side of it in which the
  torque applied was not the one commanded (the clamp at the motors' limits or the rate limit acted; None for a
  log from before ``tau_applied``);
* ``teleop_rms_rad``: |q_s - q_m(t - T1)| over the tele-operated cycles (the master as the slave received it),
  and ``teleop_tracking_rms_rad``: the tracker's |q_ref - q_s| over them (its target the proxy);
* ``autonomous_rms_rad``: |q_ref - q_s| over the cycles that replay the recording (the approach excluded);
* ``master_follow_rms_rad``: |q_m - q_s(t - T2)| over the cycles the operator is in autonomous mode;
* ``drift_after_rad``: |q_m - q_s(t - T2)| when the operator asks to take over after an autonomous phase
  (at rest if the replay is done by then: the presets ask after it);
* ``pc_active_steps``: the steps each port's PC cut a wave, per mode;
* ``contact_force_mean_N``: per mode, the mean ``f_contact`` over the mode's contact window (its steps from its
  first contact to its last), and ``force_replay_ratio``, the autonomous mean over the tele-operated one;
* ``torque_tracking_rms_nm``: per mode, |tau_int - tau_goal| over its steps in contact (``tau_int`` nonzero)
  with a goal: how closely the arm pushed what the coupling asked (tele-operation) or the recording holds;
* ``free_motion``: over the steps with no contact in the last ``FREE_AFTER_S`` and a tracker on, their number,
  the share the clamp or the rate limit acted in (``limited_frac``), and the applied torque's total variation
  ``torque_tv_nm`` (the sum of |Δtau_applied| over joints and consecutive free steps);
* ``passivity_ok``: ``E_obs`` never below ``-PASSIVITY_TOL_J``, checked at every step through both switches.
"""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np

from common.runtime.summary import PASSIVITY_TOL_J
from common.wire.codec import REPLAY_STATES

SWITCH_WINDOW_S = 0.5  # [s] after a switch in which its error is taken
FREE_AFTER_S = 0.5  # [s] without contact after which a step counts as free motion
_REPLAYING = REPLAY_STATES.index("replay")


def _norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->i", a, a))


def teleop_figures(rows: Iterable[dict[str, np.ndarray]], modes: list[dict[str, Any]], ts_s: float) -> dict[str, Any]:
    """The figures of the module docstring from the log's rows, a chunk at a time (lockstep's log through
    common.runtime.runlog.chunks, a real run's through tdpa.merge.merged_chunks); ``modes``: the switches
    (times [s] on the log's ``t``), ``ts_s`` [s] the period."""
    sums = {"teleop": [0.0, 0], "autonomous": [0.0, 0], "follow": [0.0, 0]}
    pc = {"master": {"teleop": 0, "autonomous": 0}, "slave": {"teleop": 0, "autonomous": 0}}
    tracking = {"teleop": [0.0, 0]}
    e_min, e_last, n_rows = np.inf, np.nan, 0
    contact = _Interaction()
    starts = [m["t_slave"] for m in modes if m["t_slave"] is not None]
    peaks = [0.0] * len(starts)
    limited: list[int | None] = [0] * len(starts)
    backs = [m["t_req"] for m in modes if m["mode"] == "teleop" and m["t_req"] is not None]
    drift = [np.nan] * len(backs)
    for c in rows:
        t = c["t"]
        n_rows += len(t)
        q_s = c["q_r"]
        e_ref = _norm(c["q_ref"] - q_s)  # NaN where the joints are damped
        tele = (c["mode_s"] == 0) & np.isfinite(c["q_mr"][:, 0])
        _add(sums["teleop"], _norm(q_s - c["q_mr"])[tele])
        _add(sums["autonomous"], e_ref[(c["mode_s"] == 1) & (c["replay"] == _REPLAYING)])
        _add(tracking["teleop"], e_ref[(c["mode_s"] == 0) & np.isfinite(e_ref)])
        follow = _norm(c["q_m"] - c["q_sr"])
        _add(sums["follow"], follow[(c["mode_m"] == 1) & np.isfinite(follow)])
        for name, mode_col, alpha in (("master", "mode_m", "alpha_m"), ("slave", "mode_s", "alpha_s")):
            cut = c[alpha] > 0
            pc[name]["teleop"] += int(np.count_nonzero(cut & (c[mode_col] == 0)))
            pc[name]["autonomous"] += int(np.count_nonzero(cut & (c[mode_col] == 1)))
        applied = c["tau_applied"]
        cut = (applied != c["tau_r"]).any(axis=1)  # NaN (an earlier log's): != is True, told apart below
        for i, t0 in enumerate(starts):
            window = (t >= t0 - 1e-12) & (t < t0 + SWITCH_WINDOW_S) & np.isfinite(e_ref)
            if window.any():
                peaks[i] = max(peaks[i], float(e_ref[window].max()))
            around = (t >= t0 - SWITCH_WINDOW_S) & (t < t0 + SWITCH_WINDOW_S)
            if around.any() and limited[i] is not None:
                limited[i] = None if np.isnan(applied[around]).any() else limited[i] + int(np.count_nonzero(cut & around))
        for i, t0 in enumerate(backs):
            if np.isnan(drift[i]) and len(t) and t[0] - 0.5 * ts_s <= t0 <= t[-1] + 0.5 * ts_s:
                j = int(np.clip(np.searchsorted(t, t0), 1, len(t) - 1)) if len(t) > 1 else 0
                j = j - 1 if len(t) > 1 and abs(t[j - 1] - t0) <= abs(t[j] - t0) else j  # the nearest row
                drift[i] = float(follow[j])
        contact.add(c, cut)
        e = c["E_obs"][np.isfinite(c["E_obs"])]
        if e.size:
            e_min, e_last = min(e_min, float(e.min())), float(e[-1])

    def rms(key: str) -> float | None:
        total, count = sums[key]
        return float(np.sqrt(total / count)) if count else None

    return {
        "modes": modes,
        "switch_error_rad": peaks,
        "switch_error_max_rad": max(peaks, default=None),
        "switch_limited_steps": limited,
        "teleop_rms_rad": rms("teleop"),
        "teleop_tracking_rms_rad": float(np.sqrt(tracking["teleop"][0] / tracking["teleop"][1]))
        if tracking["teleop"][1] else None,
        "autonomous_rms_rad": rms("autonomous"),
        "master_follow_rms_rad": rms("follow"),
        "drift_after_rad": drift,
        "pc_active_steps": pc,
        **contact.figures(),
        "E_obs_min_J": e_min if n_rows else None,
        "E_obs_final_J": e_last,
        "passivity_ok": bool(n_rows) and e_min >= -PASSIVITY_TOL_J,
    }


class _Interaction:
    """The contact and free-motion figures of the module docstring, a chunk of rows at a time."""

    def __init__(self) -> None:
        self.seen = {0: 0, 1: 0}  # steps of each mode so far
        self.first: dict[int, int] = {}  # the index, in its mode's steps, of its first and last contact
        self.last: dict[int, int] = {}
        self.force = {0: 0.0, 1: 0.0}  # the sum of f_contact over each mode's steps [N]
        self.tracking = {0: [0.0, 0], 1: [0.0, 0]}
        self.free = [0, 0, 0.0]  # steps, limited steps, total variation [N·m]
        self.last_contact_t = -np.inf
        self.prev_tau: np.ndarray | None = None  # the last row's tau_applied if it was free

    def add(self, c: dict[str, np.ndarray], limited: np.ndarray) -> None:
        """The chunk of rows ``c``, with ``limited`` [bool], shape (rows,): the rows whose applied torque was not
        the one commanded."""
        t, f, mode = c["t"], c["f_contact"], c["mode_s"]
        for m in (0, 1):
            at = np.flatnonzero(mode == m)
            touching = np.flatnonzero(f[at] > 0)
            if touching.size:
                self.first.setdefault(m, self.seen[m] + int(touching[0]))
                self.last[m] = self.seen[m] + int(touching[-1])
                self.force[m] += float(f[at].sum())
            self.seen[m] += at.size
            goal = c.get("tau_goal")
            if goal is not None:
                push = (mode == m) & (np.abs(c["tau_int"]).max(axis=1) > 0) & np.isfinite(goal[:, 0])
                _add(self.tracking[m], _norm(c["tau_int"] - goal)[push])
        touched = np.where(f > 0, t, -np.inf)
        since = np.maximum.accumulate(np.maximum(touched, self.last_contact_t))  # the last contact up to each step
        if t.size:
            self.last_contact_t = float(since[-1])
        free = (t - since >= FREE_AFTER_S) & np.isfinite(c["q_ref"][:, 0])
        applied = c["tau_applied"]
        self.free[0] += int(np.count_nonzero(free))
        self.free[1] += int(np.count_nonzero(free & limited))
        prev = np.concatenate([[self.prev_tau is not None], free[:-1]]) if t.size else free
        before = np.vstack([self.prev_tau if self.prev_tau is not None else applied[:1], applied[:-1]])
        step = free & prev
        self.free[2] += float(np.abs(applied[step] - before[step]).sum())
        if t.size:
            self.prev_tau = applied[-1].copy() if free[-1] else None

    def figures(self) -> dict[str, Any]:
        names = {0: "teleop", 1: "autonomous"}
        mean = {names[m]: self.force[m] / (self.last[m] - self.first[m] + 1) if m in self.first else None
                for m in (0, 1)}
        tele, auto = mean["teleop"], mean["autonomous"]
        return {"contact_force_mean_N": mean,
                "force_replay_ratio": auto / tele if tele and auto is not None else None,
                "torque_tracking_rms_nm": {names[m]: float(np.sqrt(s / k)) if k else None
                                           for m, (s, k) in self.tracking.items()},
                "free_motion": {"steps": self.free[0], "limited_frac": self.free[1] / self.free[0] if self.free[0]
                                else None, "torque_tv_nm": self.free[2]}}


def _add(acc: list, values: np.ndarray) -> None:
    acc[0] += float(values @ values)
    acc[1] += int(values.size)


def mode_switches(operator: list[dict[str, Any]], slave: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The ``modes`` list: each operator switch ``{mode, epoch, forced, t_req, t_ack}`` with the time ``t_slave``
    of the slave's switch ``{transition, epoch, t}`` of the same epoch and mode (times [s] on one axis)."""
    at_slave = {(s["epoch"], s["transition"].split("->")[1]): s["t"] for s in slave}
    return [{"mode": o["mode"], "epoch": o["epoch"], "forced": o["forced"], "t_req": o["t_req"],
             "t_slave": at_slave.get((o["epoch"], "A" if o["mode"] == "autonomous" else "T")), "t_ack": o["t_ack"]}
            for o in operator]


def lockstep_modes(requester, follower, ts_s: float) -> list[dict[str, Any]]:
    """:func:`mode_switches` of a lockstep run, whose cores count the same cycles (``ts_s`` [s] each)."""
    def t(cycle: int | None) -> float | None:
        return None if cycle is None else cycle * ts_s

    return mode_switches([{"mode": o.mode.value, "epoch": o.epoch, "forced": o.forced, "t_req": t(o.t_req),
                           "t_ack": t(o.t_ack)} for o in requester.switches],
                         [{"transition": s.transition.value, "epoch": s.epoch, "t": t(s.t)} for s in follower.switches])


def real_run_modes(robot: dict[str, Any], operator: dict[str, Any], r_log: dict[str, np.ndarray],
                   o_log: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """:func:`mode_switches` of a real run on the robot's time ``t`` [s]: the slave's switches from the robot
    node's summary (its cycles; its log keeps every ``log.every_cycles``-th from its first), the operator's from
    the operator node's (its process cycles; its log's rows start at its session's first cycle), placed by the
    host clock both logs stamp (to the nearest logged row)."""
    r_clock, o_clock = r_log["t_clock"], o_log["t_clock"]
    start = operator["session_start_cycle"]
    r_every, o_every = robot["log"]["every_cycles"], operator["log"]["every_cycles"]  # --log-every

    def robot_t(cycle: int | None) -> float | None:
        row = None if cycle is None else cycle // r_every
        return float(r_log["t"][row]) if row is not None and 0 <= row < len(r_log["t"]) else None

    def operator_t(cycle: int | None) -> float | None:
        row = None if cycle is None or start is None else (cycle - start) // o_every
        if row is None or not 0 <= row < len(o_clock) or not len(r_clock):
            return None
        return float(o_clock[row] - r_clock[0] + r_log["t"][0])

    return mode_switches([{"mode": o["mode"], "epoch": o["epoch"], "forced": o["forced"],
                           "t_req": operator_t(o["req_cycle"]), "t_ack": operator_t(o["ack_cycle"])}
                          for o in operator["modes"]],
                         [{"transition": s["transition"], "epoch": s["epoch"], "t": robot_t(s["cycle"])}
                          for s in robot["modes"]])
