"""The NFTSM tracker (common/control/nftsm.py) on a known coupled arm, and its prescribed-performance torque
tracking (common/control/ppc.py): the γ₂ schedule, the sliding time against its bound, the speed clamp, and a
push held against a wall through the observer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.config.load import load_scenario
from common.control.nftsm import Nftsm, NftsmConfig, gamma2
from common.control.ppc import Funnel, PpcConfig
from common.control.tracker import TRACKERS, Demand
from common.errors import ConfigError
from coupled_arm import CoupledArm

TS = 1e-3


def _nftsm(arm=None, limits=np.inf, **cfg) -> Nftsm:
    return Nftsm(NftsmConfig(**cfg), arm or CoupledArm(), 2, TS, np.full(2, limits))


def test_gamma2_follows_the_schedule_of_42() -> None:
    cfg = NftsmConfig()  # ϖ = 0.01, ϖ₁..₄ = 0.4, 0.9, 1.1, 5
    r = np.array([1.0, 0.0111, 0.0101, 0.0099, 0.005, 0.001, 0.0, -1.0])
    assert gamma2(r, cfg).tolist() == pytest.approx([0.4, 0.9, 0.9, 1.1, 2.0, 5.0, 5.0, 0.4])


def test_a_target_step_reaches_the_varpi_ball_within_the_bound_and_then_keeps_converging() -> None:
    """0.05 rad on both joints at rest, exact model: s = 0 is reached, then r slides to ϖ within the bound of
    (67)-(68), and on to ϖ/10 (only asymptotically: both exponents exceed 1 there)."""
    arm = CoupledArm()
    tracker = _nftsm(arm)
    q, dq = np.zeros(2), np.zeros(2)
    target = Demand.of_positions(np.full(2, 0.05), np.zeros(2), np.zeros(2))
    reach = tenth = None
    for k in range(5000):
        tau = tracker.compute(q, dq, target)
        dq = arm.step(dq, tau, TS)
        q = q + TS * dq
        err = np.abs(q - 0.05).max()
        if reach is None and err <= tracker.cfg.varpi:
            reach = (k + 1) * TS
        if reach is not None and err <= tracker.cfg.varpi / 10:
            tenth = (k + 1) * TS
            break
    bound = tracker.sliding_time_bound_s(float(np.linalg.eigvalsh(arm.M).max()))
    assert reach is not None and tenth is not None, (reach, tenth)
    assert reach <= bound and tenth > reach, (reach, bound)
    assert math.isinf(_nftsm(c2=(0.0,)).sliding_time_bound_s(1.0))  # no terminal reaching term: no bound


def test_the_boundary_layer_stops_the_terminal_term_chattering_at_rest() -> None:
    """After a step, held at the target: without the layer, sig(s)^δ₂'s infinite slope at s = 0 makes the
    discrete loop limit-cycle about s = 0 and the torque flips each step; with it the torque settles. Both
    hold the target as closely."""
    def settled(phi: float) -> tuple[float, float]:
        arm = CoupledArm()
        tracker = _nftsm(arm, boundary=phi)
        q, dq = np.zeros(2), np.zeros(2)
        target = Demand.of_positions(np.full(2, 0.05), np.zeros(2), np.zeros(2))
        taus = []
        for _ in range(3000):
            taus.append(tracker.compute(q, dq, target))
            dq = arm.step(dq, taus[-1], TS)
            q = q + TS * dq
        return float(np.abs(np.diff(taus[2000:], axis=0)).sum()), float(np.abs(q - 0.05).max())

    (chatter, err_none), (calm, err_layer) = settled(0.0), settled(0.01)
    assert chatter > 100.0 and calm < 1e-2, (chatter, calm)  # [N·m] over the last second
    assert max(err_none, err_layer) < 1e-4
    with pytest.raises(ConfigError, match="boundary"):
        NftsmConfig(boundary=-0.1)


def test_the_funnel_restarts_when_the_push_asked_starts_or_ends_while_the_arm_touches() -> None:
    """A replayed lift-off with the arm still on the surface (the recording's push goes to 0, the estimate stays)
    is a contact event as an onset is: the funnel starts again around the new error, once per event."""
    tracker = _nftsm(ppc=PpcConfig(enabled=True))
    touching = np.array([3.0, 0.0])  # the estimated push: in contact throughout
    resets = []
    for goal in ([3.0, 0.0],) * 5 + ([0.0, 0.0],) * 5 + ([3.0, 0.0],) * 5:
        tracker.compute(np.zeros(2), np.zeros(2), Demand(np.zeros(2), np.zeros(2), np.zeros(2), True,
                                                         np.array(goal), touching, np.zeros(2)))
        resets.append(tracker.funnel.resets)
    assert resets == [1] * 5 + [2] * 5 + [3] * 5  # the onset, the goal's end, its start again


def test_a_goal_that_pulls_the_arm_off_the_surface_ends_the_goals_contact_however_large() -> None:
    """Under a sharp delay a burst of waves can swing the coupling's pull to draw the arm away: a contact
    pushes one way only, so a goal against the arm's push is the goal's contact ending, as a goal of 0 is; a
    goal sideways to the push is no contact either."""
    tracker = _nftsm(ppc=PpcConfig(enabled=True))
    touching = np.array([3.0, 1.0])
    resets = []
    for goal in ([3.0, 1.0],) * 3 + ([-20.0, -5.0],) * 3 + ([2.0, 0.5],) * 3 + ([-1.0, 3.0],) * 3:
        tracker.compute(np.zeros(2), np.zeros(2), Demand(np.zeros(2), np.zeros(2), np.zeros(2), False,
                                                         np.array(goal), touching, np.zeros(2)))
        resets.append(tracker.funnel.resets)
    assert resets == [1] * 3 + [2] * 3 + [3] * 3 + [4] * 3


def test_the_reference_velocity_stays_within_the_joints_speed_limits() -> None:
    tracker = _nftsm(limits=0.2)
    far = Demand.of_positions(np.array([1.0, -1.0]), np.zeros(2), np.zeros(2))
    tracker.compute(np.zeros(2), np.zeros(2), far)
    # s = k (q̇ - q̇_r) at rest: the reference speed is what the clamp let through
    assert np.abs(tracker.s).tolist() == pytest.approx([0.2, 0.2])
    unclamped = _nftsm()
    unclamped.compute(np.zeros(2), np.zeros(2), far)
    assert np.abs(unclamped.s).min() > 10.0


def _against_a_wall(ppc: bool, steps: int = 4000, depth: float = 0.005, hybrid: bool = True
                    ) -> tuple[np.ndarray, Nftsm]:
    """The arm held still by a wall it is asked ``depth`` [rad] into (5 mm), and to push it with 2 N·m on joint 1:
    all the torque goes into the wall, and the observer sees it after a first-order lag of 20 ms (its estimate,
    capped at 5 N·m, compensated). The estimated push per step, shape (steps, 2)."""
    tracker = _nftsm(ppc=PpcConfig(enabled=ppc, kappa0_nm=3.0, kappa_inf_nm=0.2, hybrid=hybrid))
    q = dq = np.zeros(2)
    goal = np.array([2.0, 0.0])
    push_hat = np.zeros(2)
    pushes = np.empty((steps, 2))
    for k in range(steps):
        demand = Demand(np.array([depth, 0.0]), np.zeros(2), np.zeros(2), False, goal, push_hat,
                        np.clip(-push_hat, -5.0, 5.0))
        tau = tracker.compute(q, dq, demand)
        push_hat = push_hat + TS / 0.02 * (tau - push_hat)
        pushes[k] = push_hat
    return pushes, tracker


def test_the_funnel_holds_the_push_the_channel_asks_for_and_without_it_the_compensation_winds_up() -> None:
    pushes, tracker = _against_a_wall(ppc=True)
    funnel = tracker.funnel
    assert funnel.resets >= 1 and funnel.violations == 0
    assert abs(pushes[-1, 0] - 2.0) < tracker.cfg.ppc.p * tracker.cfg.ppc.kappa_inf_nm
    free, _ = _against_a_wall(ppc=False)
    assert free[-1, 0] > 4.0  # compensation plus the position error: integral action, up to the cap and beyond


def test_in_contact_the_hybrid_law_renders_the_asked_push_however_deep_the_target_and_the_papers_form_does_not(
        ) -> None:
    """A target 50 mm into the wall: the paper's form adds its funnel term to sliding terms that push with the
    whole position error, and the error leaves the funnel; the hybrid law puts the asked push in the position
    feedback's place along the push, and holds it."""
    hybrid, t_h = _against_a_wall(ppc=True, depth=0.05)
    paper, t_p = _against_a_wall(ppc=True, depth=0.05, hybrid=False)
    assert abs(hybrid[-1, 0] - 2.0) < 0.25 and abs(paper[-1, 0] - 2.0) > 1.5
    assert t_p.funnel.violations > 3000


def test_the_funnel_narrows_resets_around_the_error_and_counts_the_steps_it_clamps() -> None:
    cfg = PpcConfig(kappa0_nm=4.0, kappa_inf_nm=0.5, rate_1_s=10.0)
    f = Funnel(cfg, 1, TS)
    c = np.ones(1)
    assert f.kappa()[0] == pytest.approx(4.0)
    assert f.step(np.zeros(1), c)[0] == 0.0
    for _ in range(999):
        f.step(np.zeros(1), c)
    assert f.kappa()[0] == pytest.approx(0.5 + 3.5 * math.exp(-10.0), rel=1e-9)
    e = f.step(np.array([0.2]), c)[0]
    assert e > 0.2 and f.step(np.array([-0.2]), c)[0] == pytest.approx(-e, rel=1e-3)  # odd, and beyond ℇ
    f.step(np.array([3.0]), c)  # outside the narrowed funnel: clamped
    assert f.violations == 1
    f.reset(np.array([3.0]))
    assert f.kappa()[0] == pytest.approx(3.0 / (cfg.p * cfg.reset_margin))  # the error starts inside
    f.step(np.array([3.0]), c)
    assert f.violations == 1
    # the goal is lagged as the observer's estimate is: it starts where asked, then follows at ts / (T + ts)
    assert f.goal(np.array([2.0]))[0] == 2.0
    assert f.goal(np.array([4.0]))[0] == pytest.approx(2.0 + 2.0 * TS / (cfg.goal_filter_s + TS))


def test_the_tangents_slope_is_capped_at_max_gain_and_is_the_tangent_below_it() -> None:
    """c dϵ/dℇ stays at or below max_gain across the funnel and beyond it, ϵ is continuous and odd, and where
    the cap does not bind it is the paper's tangent."""
    cfg = PpcConfig(kappa0_nm=2.0, kappa_inf_nm=1.0, max_gain=15.0)
    gain = np.full(1, 0.5)
    errs = np.linspace(-3.0, 3.0, 6001)
    eps = np.array([Funnel(cfg, 1, TS).step(np.array([e]), gain)[0] for e in errs])  # each at ϰ = ϰ0
    slope = gain[0] * np.diff(eps) / np.diff(errs)
    assert slope.max() <= 15.0 * (1 + 1e-3) and slope.min() > 0.0  # so continuous, and monotone
    assert slope.max() > 14.0  # the cap binds near the wall
    assert eps[:3000] == pytest.approx(-eps[:3000:-1], rel=1e-9)  # odd
    small = np.abs(errs) < 0.5
    assert np.allclose(eps[small], errs[small] + np.tan(0.25 * math.pi * errs[small]), rtol=1e-9)


def test_without_the_slope_cap_the_push_loop_through_the_observer_swings_every_period() -> None:
    """The estimate follows the torque by ts / (T + ts) a period, as in rigid contact, and the law's other terms
    push 6 N·m more than asked, so the error sits near the funnel's wall. There the tangent's slope makes the
    loop gain exceed (T + ts) / ts and the torque swings each period; with the cap it settles."""
    def run(max_gain: float) -> np.ndarray:
        f = Funnel(PpcConfig(kappa0_nm=1.01, kappa_inf_nm=1.0, max_gain=max_gain), 1, TS)
        gain, goal, push, taus = np.full(1, 0.5), 5.0, np.array([5.0]), []
        for _ in range(400):
            tau = 11.0 + gain * f.step(goal - push, gain)
            push = push + TS / (0.02 + TS) * (tau - push)
            taus.append(tau[0])
        return np.array(taus[-100:])
    capped, uncapped = run(15.0), run(1e9)
    assert np.abs(np.diff(capped)).max() < 1e-3
    assert np.abs(np.diff(uncapped)).mean() > 3.0  # swings of several N·m a period


def test_a_torque_tracking_gain_above_the_slope_cap_fails_in_one_line() -> None:
    with pytest.raises(ConfigError, match="max_gain = 15.0 must exceed .*c8"):
        _nftsm(c8=(6.0,), ppc=PpcConfig(enabled=True))


def test_the_plugin_builds_from_the_scenario_and_bad_keys_fail_in_one_line() -> None:
    """planar-teleop keeps computed torque's keys in their own table: the name alone switches the tracker."""
    nftsm = ["teleop.tracker.name=nftsm", "observer.name=disturbance"]
    sc = load_scenario("planar-teleop", overrides=[*nftsm, "teleop.tracker.nftsm.c3=[2.0, 1.0]",
                                                   "teleop.tracker.nftsm.ppc.kappa_inf_nm=0.3"])
    assert isinstance(sc.teleop.tracker.params, NftsmConfig) and TRACKERS["nftsm"].config is NftsmConfig
    assert sc.teleop.tracker.params.ppc.kappa_inf_nm == 0.3 and sc.teleop.tracker.params.c3 == (2.0, 1.0)
    flat = load_scenario("planar-teleop", overrides=[*nftsm, "teleop.tracker.adaptive=true"])
    assert flat.teleop.tracker.params.adaptive  # the picked tracker's keys may also sit flat
    with pytest.raises(ConfigError, match="set it in one place"):
        load_scenario("planar-teleop", overrides=[*nftsm, "teleop.tracker.c3=[3.0]"])  # the preset has nftsm.c3
    with pytest.raises(ConfigError, match="unknown key 'teleop.tracker.nftsm.c9'"):
        load_scenario("planar-teleop", overrides=["teleop.tracker.nftsm.c9=1.0"])  # checked, though not picked
    with pytest.raises(ConfigError, match="applied twice") as err:  # the wall preset feeds computed torque forward
        load_scenario("planar-teleop-wall", overrides=nftsm)
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="observer's estimate") as err:
        load_scenario("planar-teleop", overrides=["teleop.tracker.name=nftsm"])
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="varpi_1..4 must satisfy"):
        NftsmConfig(varpi_2=1.2)
    with pytest.raises(ConfigError, match="needs 1 or 2 values"):
        _nftsm(c1=(1.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match='needs fuzzy_model'):
        NftsmConfig(model="fuzzy")


def test_a_step_run_of_the_tracker_reports_its_sliding_time_beside_the_bound() -> None:
    """The planar arm in MuJoCo with planar-excite's tracker, NFTSM (its friction-free rigid-body model is the
    feedforward): the summary's measured time into the ϖ-ball is within the bound computed from the preset's
    gains, and computed torque, which has no bound, is timed the same."""
    from tdpa.lockstep import simulate

    step = ["excitation.trajectory=step", "excitation.control=tracker", "scenario.duration_s=1.5"]
    s = simulate(load_scenario("planar-excite", overrides=step), record=False).summary
    assert s["stable"] and s["varpi_rad"] == 0.01
    assert s["sliding_time_s"] is not None and s["sliding_time_s"] <= s["sliding_time_bound_s"], s
    assert s["varpi_tenth_time_s"] > s["sliding_time_s"]
    ct = simulate(load_scenario("planar-excite", overrides=[*step, "teleop.tracker.name=computed_torque"]),
                  record=False).summary
    assert ct["sliding_time_s"] is not None and "sliding_time_bound_s" not in ct


@pytest.mark.parametrize("arm", ["planar", "fr3"])
def test_the_step_run_presets_carry_the_tele_operation_presets_gains(arm: str) -> None:
    """planar-excite and fr3-excite time the tracker of planar-teleop and fr3-teleop: the same keys."""
    nftsm = ["teleop.tracker.name=nftsm", "observer.name=disturbance", "teleop.replay_torque=none"]
    teleop = load_scenario(f"{arm}-teleop", overrides=nftsm).teleop.tracker.params
    excite = load_scenario(f"{arm}-excite", overrides=["excitation.control=tracker"]).teleop.tracker.params
    assert excite == teleop


def _wall_at_zero_delay(tmp_path, *ppc: str) -> tuple[int, int]:
    """`planar-teleop-wall`'s tele-operated contact (the target 20 mm beyond the wall from 4.5 s to 8.5 s) with the
    `nftsm` baseline at zero delay: (funnel violations, tele-operated contact episodes)."""
    from common.runtime import runlog
    from tdpa.baselines import baseline
    from tdpa.lockstep import simulate

    sc = load_scenario("planar-teleop-wall", overrides=[
        *baseline("nftsm").overrides, "scenario.duration_s=9.0", "netem.up.spec='delay 0ms'",
        "netem.down.spec='delay 0ms'", *(f"teleop.tracker.nftsm.ppc.{kv}" for kv in ppc)])
    res = simulate(sc, out_dir=tmp_path)
    force = runlog.load(tmp_path)["f_contact"] > 0.1
    return res.summary["robot"]["tracker"]["funnel_violations"], int((~force[:-1] & force[1:]).sum())


def test_at_zero_delay_the_papers_form_bounces_on_the_wall_and_the_hybrid_law_holds_its_funnel(tmp_path) -> None:
    """The loop through the observer: the paper's additive form, its tangent unbounded, flips the torque every
    period near the funnel's wall and the contact bounces; the hybrid law with the capped slope stays down."""
    violations, episodes = _wall_at_zero_delay(tmp_path / "hybrid")
    assert violations == 0 and episodes <= 2
    violations, episodes = _wall_at_zero_delay(tmp_path / "paper", "hybrid=false", "max_gain=1e9")
    assert violations > 100 and episodes > 10  # measured: 176 and 88
