"""The torque observer (common/control/disturbance_observer.py): its first-order law on a known coupled arm, and the
plugin as the runs build it."""

from __future__ import annotations

import numpy as np
import pytest

from common.config.load import load_scenario
from common.control.disturbance_observer import DisturbanceObserver
from common.control.dynamics import stick_slack
from common.control.observer import NoObserver
from common.errors import ConfigError
from coupled_arm import CoupledArm


class _StickyJoint:
    """One joint of inertia M [kg·m²] with dry friction of size F [N·m] (common/control/dynamics.stick_slack), its
    slack reported unless ``smooth`` (the friction then taken as F tanh(q̇ / ε) alone, 0 at rest)."""

    M, F, EPS = 1.0, 1.137, 1e-2

    def __init__(self, smooth: bool) -> None:
        self.smooth = smooth

    def terms(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dry, slack = stick_slack(np.array([self.F]), dq, self.EPS)
        return np.array([[self.M]]), dry, 0.0 * slack if self.smooth else slack

    def step(self, dq: float, net: float, ts: float) -> float:
        """dq [rad/s] after one step of the net torque ``net`` [N·m] under Coulomb's law: it sticks at rest while
        |net| <= F, and stops where sliding would reverse it."""
        if dq == 0.0 and abs(net) <= self.F:
            return 0.0
        new = dq + ts * (net - self.F * np.sign(dq if dq != 0.0 else net)) / self.M
        return 0.0 if dq != 0.0 and np.sign(new) != np.sign(dq) else new


def test_a_torque_step_is_estimated_first_order_with_its_time_constant_and_no_steady_error() -> None:
    arm, ts, T = CoupledArm(), 1e-3, 0.02
    obs = DisturbanceObserver(arm, 2, ts, time_constant_s=T, comp_limit_nm=0.5)
    q, dq = np.zeros(2), np.zeros(2)
    push = np.array([1.0, -2.0])
    tau = np.array([0.3, 0.1])  # the motors' own torque is known to the observer, not estimated
    hat = []
    for k in range(200):
        ext = push if k >= 20 else np.zeros(2)
        dq = arm.step(dq, tau + ext, ts)
        q = q + ts * dq
        hat.append(obs.estimate(q, dq, tau).copy())
    hat = np.array(hat)
    rise = np.argmax(hat[20:] / push >= 1 - np.exp(-1), axis=0) * ts  # each joint's 63 % rise after the step
    assert np.all(np.abs(rise - T) <= 0.3 * T), rise
    assert np.abs(hat[:20]).max() < 1e-12 and np.allclose(hat[-1], push, rtol=1e-3)
    assert np.allclose(obs.compensation(), [0.5, -0.5])  # capped
    assert np.allclose(obs.time_constants_s(q, dq), T)


@pytest.mark.parametrize("smooth", [False, True])
def test_a_push_that_a_held_joint_s_dry_friction_shares_is_estimated_whole(smooth: bool) -> None:
    """A 5 N·m step on a joint its motor holds at 0 with a PD: it slides until the motor and friction hold it, and
    then friction holds an unknown part of the push. With the slack the estimate stays at the push; with the
    friction smooth (0 at rest) it drifts to the motor's share, off by the friction's."""
    joint, ts = _StickyJoint(smooth), 1e-3
    obs = DisturbanceObserver(joint, 1, ts, time_constant_s=0.02, comp_limit_nm=10.0)
    q = dq = 0.0
    for k in range(1500):
        push = 5.0 if k >= 20 else 0.0
        tau = -300.0 * q - 30.0 * dq
        dq = joint.step(dq, tau + push, ts)
        q += ts * dq
        hat = obs.estimate(np.array([q]), np.array([dq]), np.array([tau]))[0]
    held_by_friction = 5.0 + tau  # the motor's -tau holds the rest
    assert dq == 0.0 and 0.05 < held_by_friction <= joint.F, held_by_friction
    if smooth:
        assert hat == pytest.approx(-tau, rel=1e-3)
    else:
        assert hat == pytest.approx(5.0, rel=1e-2)


def test_the_observer_plugin_is_built_from_the_scenario_and_none_logs_nan(tmp_path) -> None:
    sc = load_scenario("planar-excite", overrides=["observer.name=disturbance", "observer.time_constant_s=0.05"])
    obs = sc.observer.build(sc.observer_arm(), 1e-3)
    assert isinstance(obs, DisturbanceObserver) and obs.time_constant_s == 0.05
    assert np.isnan(NoObserver(2).estimate(np.zeros(2), np.zeros(2), np.zeros(2))).all()
    with pytest.raises(ConfigError, match='needs fuzzy_model'):
        load_scenario("planar-excite", overrides=["observer.name=disturbance", "observer.model=fuzzy"])
    with pytest.raises(ConfigError, match="not found"):
        load_scenario("planar-excite", overrides=["observer.name=disturbance", "observer.model=fuzzy",
                                                  f"observer.fuzzy_model='{tmp_path / 'none.npz'}'"])
