"""Tele-operation in lockstep (tdpa/teleop_lockstep.py): the switches, the replay, passivity through both
switches, the protocol under loss and a blackout, the raw-positions ablation, and the replay file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from common.config.load import load_scenario
from common.control.replay import RECORDING_FILE, Recording
from common.errors import ConfigError
from netem.link import Link
from netem.delay import Delay
from tdpa.lockstep import simulate

# planar-teleop made short: a move out and back recorded, autonomous at 3.2 s (the approach, then the 3.2 s of
# recording and the stop), tele-operation again at 8.4 s, once the replay is done (the operator's clock starts
# at its session, a delay after the simulation's)
SHORT = ["scenario.duration_s=9.2", 'teleop.switch=[{t = 3.2, mode = "autonomous"}, {t = 8.4, mode = "teleop"}]',
         'teleop.human.script=[{t = 0.3, kind = "move", q = [0.85, -1.45], duration_s = 1.2}, '
         '{t = 1.7, kind = "move", q = [0.6, -1.2], duration_s = 1.2}]']


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    out = tmp_path_factory.mktemp("teleop")
    return simulate(load_scenario("planar-teleop", overrides=SHORT), out_dir=out)


def test_both_switches_are_acknowledged_once_each_under_loss(short) -> None:
    s = short.summary
    assert s["stable"] and s["topology"] == "teleop"
    assert s["packets"]["lost"] > 0  # the preset's 3 % loss
    assert [(m["mode"], m["epoch"], m["forced"]) for m in s["modes"]] == [("autonomous", 1, False), ("teleop", 2, False)]
    for m in s["modes"]:  # requested, switched at the slave a delay later, acknowledged a round trip later
        assert m["t_req"] < m["t_slave"] < m["t_ack"] < m["t_req"] + 0.5
    slave = short.robots[0]
    assert [sw.transition.value for sw in slave.follower.switches] == ["T->A", "A->T"]


def test_passive_through_both_switches_without_an_energy_reset(short) -> None:
    s, log = short.summary, short.arrays
    assert s["passivity_ok"] and s["E_obs_min_J"] >= -s["passivity_tol_J"]
    # the ports' energies only grow across the switches: nothing was reset
    for name in ("Es_in", "Es_out", "Em_in", "Em_out"):
        assert np.all(np.diff(log[name]) >= 0), name
    assert log["Em_in"][-1] > 0 and log["Es_in"][-1] > 0


def test_the_replay_starts_where_the_slave_is_and_leaves_no_drift(short) -> None:
    s, log = short.summary, short.arrays
    auto = log["mode_s"] == 1
    first = np.flatnonzero(auto)[0]
    assert np.linalg.norm(log["q_ref"][first] - log["q_r"][first]) < 1e-9  # the approach starts at the slave
    assert set(np.unique(log["replay"][auto])) == {1.0, 2.0, 3.0}  # approach, replay, done
    t_to_a, a_to_t = s["switch_error_rad"]
    assert s["switch_limited_steps"] == [0, 0]  # no torque clamped or rate-limited within 0.5 s of a switch
    assert t_to_a <= 2 * s["autonomous_rms_rad"] + 1e-6
    assert a_to_t <= 2 * s["teleop_tracking_rms_rad"]
    assert s["drift_after_rad"][0] <= s["teleop_rms_rad"]
    assert s["master_follow_rms_rad"] < 0.05  # the master followed the replaying slave
    # the replay is the recording: the autonomous target runs through the recorded positions
    rec = np.load(short.out_dir / RECORDING_FILE)
    replaying = auto & (log["replay"] == 2)
    dist = np.min(np.linalg.norm(log["q_ref"][replaying][::50, None, :] - rec["q"][None, :, :], axis=2), axis=1)
    assert dist.max() < 5e-3


def test_the_paper_master_law_follows_the_replaying_slave_in_the_spring_s_place(short, tmp_path) -> None:
    """teleop.master_law = "nftsm": in autonomous mode the master's NFTSM tracks the received slave position
    (and its velocity from the slave's stamps) instead of the position channel's spring; the channel stays
    passive through both switches, and the master follows the replay more closely than the spring does."""
    law = simulate(load_scenario("planar-teleop", overrides=[*SHORT, "teleop.master_law=nftsm"]), out_dir=tmp_path).summary
    assert law["stable"] and law["passivity_ok"] and all(m["t_ack"] is not None for m in law["modes"])
    assert law["master_follow_rms_rad"] < short.summary["master_follow_rms_rad"]
    with pytest.raises(ConfigError, match="master_law = 'pd' is not valid; choose one of: impedance, nftsm"):
        load_scenario("planar-teleop", overrides=["teleop.master_law=pd"])


def test_the_human_lets_go_at_the_request_and_grasps_at_the_ack(short) -> None:
    log, s = short.arrays, short.summary
    t = log["t"]
    req, back = s["modes"][0]["t_req"], s["modes"][1]["t_ack"]
    released = (t > req + 0.25) & (t < back)  # after the grip's 0.2 s ramp, until the re-grasp
    assert np.abs(log["tau_h"][released]).max() == 0.0
    assert np.abs(log["tau_h"][(t > 0.5) & (t < req)]).max() > 0.1


class _Blackout:
    """A link that loses everything sent between ``start_s`` and ``stop_s`` [s]: a cut cable."""

    def __init__(self, inner: Link, start_s: float, stop_s: float) -> None:
        self.inner, self.start, self.stop = inner, int(start_s * 1e9), int(stop_s * 1e9)

    def transmit(self, now_ns: int, data: bytes) -> list[tuple[int, bytes]]:
        return [] if self.start <= now_ns < self.stop else self.inner.transmit(now_ns, data)


def test_a_request_during_a_blackout_is_kept_and_acted_on_when_the_link_returns() -> None:
    sc = load_scenario("planar-teleop", overrides=[*SHORT, "scenario.duration_s=5.0"])
    up = Link(Delay(50.0), seed=1)
    down = _Blackout(Link(Delay(50.0), seed=2), 3.0, 4.5)  # operator -> slave cut around the request
    res = simulate(sc, up=up, down=down)
    s = res.summary
    slave = res.robots[0]
    assert s["stable"] and s["passivity_ok"]
    assert slave.safe_mode_summary()["entered"] == 1  # the slave saw the link go
    auto = s["modes"][0]
    assert 3.2 < auto["t_req"] < 3.3 and 4.5 < auto["t_slave"] < 4.6 and auto["t_ack"] is not None
    assert [sw.transition.value for sw in slave.follower.switches] == ["T->A"]


def test_raw_positions_is_not_passive_in_autonomous_mode_at_a_constant_100_ms() -> None:
    sc = load_scenario("planar-teleop", overrides=[*SHORT, "teleop.channel=raw-positions", "scenario.duration_s=6.0",
                                                   'netem.up.spec="delay 100ms"', 'netem.down.spec="delay 100ms"'])
    s = simulate(sc).summary
    assert s["variant"] == "raw-positions"
    assert s["master_received_J"]["autonomous"] > 1e-3 and s["slave_terminal_J"]["autonomous"] == 0.0
    assert not s["passivity_ok"]


def test_an_earlier_recording_is_replayed_and_one_of_another_robot_is_refused(short, tmp_path) -> None:
    recording = short.out_dir / RECORDING_FILE
    sc = load_scenario("planar-teleop", overrides=[f'teleop.replay_file="{recording}"',
                                                   'teleop.switch=[{t = 0.5, mode = "autonomous"}]',
                                                   "scenario.duration_s=2.0"])
    res = simulate(sc)
    log = res.arrays
    replaying = (log["mode_s"] == 1) & (log["replay"] == 2)
    rec = np.load(recording)
    assert replaying.any()
    first = np.flatnonzero(replaying)[0]
    assert np.linalg.norm(log["q_ref"][first] - rec["q"][0]) < 5e-3  # the file's start, not this run's
    fr3 = Recording(7, 0.001)
    fr3.add(np.zeros(7), np.zeros(7), np.zeros(7))
    bad = fr3.save(tmp_path / "fr3.npz")
    with pytest.raises(ConfigError, match="robot with 7 joints; this robot has 2") as err:
        simulate(load_scenario("planar-teleop", overrides=[f'teleop.replay_file="{bad}"']))
    assert "\n" not in str(err.value)


def test_the_summary_names_the_switches(short) -> None:
    s = json.loads((Path(short.out_dir) / "summary.json").read_text())
    assert {"modes", "switch_error_rad", "teleop_rms_rad", "autonomous_rms_rad", "drift_after_rad",
            "passivity_ok", "stable", "pc_active_steps", "slave_terminal_J"} <= set(s)
    assert set(s["pc_active_steps"]) == {"master", "slave"}


def test_the_steps_limited_around_a_switch_are_counted_within_half_a_second_either_side() -> None:
    from tdpa.teleop_report import teleop_figures

    n, ts = 3000, 1e-3
    t = np.arange(n) * ts
    zero, nan = np.zeros((n, 2)), np.full((n, 2), np.nan)
    cmd = np.ones((n, 2))
    applied = cmd.copy()
    applied[[400, 800, 1499, 2900], 0] = 0.5  # clamped at 0.4, 0.8, 1.499 and 2.9 s
    rows = {"t": t, "q_r": zero, "q_ref": zero, "mode_s": (t >= 1.0).astype(float), "q_mr": zero,
            "replay": np.zeros(n), "q_m": zero, "q_sr": zero, "mode_m": np.zeros(n), "alpha_m": np.zeros(n),
            "alpha_s": np.zeros(n), "E_obs": np.zeros(n), "tau_r": cmd, "tau_applied": applied,
            "f_contact": np.zeros(n), "tau_int": zero, "tau_goal": nan}
    figures = {}
    for t_slave in (2.2, 1.0, 0.3):  # [1.7, 2.7): none; [0.5, 1.5): 0.8 and 1.499 s; [-0.2, 0.8): 0.4 s
        modes = [{"mode": "autonomous", "epoch": 1, "t_req": t_slave, "t_slave": t_slave, "t_ack": t_slave,
                  "forced": False}]
        figures[t_slave] = teleop_figures([rows], modes, ts)["switch_limited_steps"]
    assert figures == {2.2: [0], 1.0: [2], 0.3: [1]}
    assert teleop_figures([{**rows, "tau_applied": nan}], modes, ts)["switch_limited_steps"] == [None]


def test_contact_force_torque_tracking_and_free_motion_are_taken_per_mode_across_chunks() -> None:
    from tdpa.teleop_report import teleop_figures

    n, ts = 4000, 1e-3
    t = np.arange(n) * ts
    zero = np.zeros((n, 2))
    mode = (t >= 2.0).astype(float)
    f = np.zeros(n)
    f[1000:1100:2] = 10.0  # tele-op: a tapping contact, on every other step of 1.000-1.098 s: 5 N over its window
    f[3000:3099] = 4.0  # autonomous: steady, 4 N
    tau_int, goal = zero.copy(), np.full((n, 2), np.nan)
    tau_int[f > 0] = [1.0, 0.0]
    goal[:] = [1.5, 0.0]  # the push asked: 0.5 N·m off wherever the arm pushes
    applied = np.zeros((n, 2))
    applied[::2, 1] = 0.1  # a torque alternating by 0.1 N·m each step
    applied[600] = [5.0, 0.0]  # and one step the clamp cut
    cmd = applied.copy()
    cmd[600] = [9.0, 0.0]
    rows = {"t": t, "q_r": zero, "q_ref": zero, "mode_s": mode, "q_mr": zero, "replay": np.zeros(n), "q_m": zero,
            "q_sr": zero, "mode_m": mode, "alpha_m": np.zeros(n), "alpha_s": np.zeros(n), "E_obs": np.zeros(n),
            "tau_r": cmd, "tau_applied": applied, "f_contact": f, "tau_int": tau_int, "tau_goal": goal}
    chunks = [{k: v[:1050] for k, v in rows.items()}, {k: v[1050:] for k, v in rows.items()}]
    got = teleop_figures(chunks, [], ts)
    assert got["contact_force_mean_N"] == {"teleop": pytest.approx(500.0 / 99), "autonomous": pytest.approx(4.0)}
    assert got["force_replay_ratio"] == pytest.approx(4.0 / (500.0 / 99))
    assert got["torque_tracking_rms_nm"] == {"teleop": pytest.approx(0.5), "autonomous": pytest.approx(0.5)}
    # free: from 0.5 s after each contact (and from the start, none before): [0, 1.0), [1.598, 3.0), [3.598, 4.0)
    free = (t < 1.0) | ((t >= 1.598 - 1e-9) & (t < 3.0)) | (t >= 3.598 - 1e-9)
    assert got["free_motion"]["steps"] == np.count_nonzero(free)
    assert got["free_motion"]["limited_frac"] == pytest.approx(1 / np.count_nonzero(free))
    pairs = free[1:] & free[:-1]
    assert got["free_motion"]["torque_tv_nm"] == pytest.approx(np.abs(np.diff(applied, axis=0))[pairs].sum())
