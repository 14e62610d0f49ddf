"""The torque observer (common/control/disturbance_observer.py): its first-order law on a known coupled arm, and the
plugin as the runs build it."""

from __future__ import annotations

import numpy as np
import pytest

from common.config.load import load_scenario
from common.control.disturbance_observer import DisturbanceObserver
from common.control.observer import NoObserver
from common.errors import ConfigError


class _CoupledArm:
    """M q̈ + D q̇ = τ + τ_ext with a constant, strongly coupled M [kg·m²] and D [N·m·s/rad]."""

    M = np.array([[1.0, 0.6], [0.6, 0.5]])
    D = np.array([0.5, 0.2])

    def terms(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.M, self.D * dq


def test_a_torque_step_is_estimated_first_order_with_its_time_constant_and_no_steady_error() -> None:
    arm, ts, T = _CoupledArm(), 1e-3, 0.02
    obs = DisturbanceObserver(arm, 2, ts, time_constant_s=T, comp_limit_nm=0.5)
    q, dq = np.zeros(2), np.zeros(2)
    push = np.array([1.0, -2.0])
    tau = np.array([0.3, 0.1])  # the motors' own torque is known to the observer, not estimated
    hat = []
    for k in range(200):
        ext = push if k >= 20 else np.zeros(2)
        ddq = np.linalg.solve(arm.M + ts * np.diag(arm.D), tau + ext - arm.D * dq)  # damping implicit, as MuJoCo's
        dq = dq + ts * ddq
        q = q + ts * dq
        hat.append(obs.estimate(q, dq, tau).copy())
    hat = np.array(hat)
    rise = np.argmax(hat[20:] / push >= 1 - np.exp(-1), axis=0) * ts  # each joint's 63 % rise after the step
    assert np.all(np.abs(rise - T) <= 0.3 * T), rise
    assert np.abs(hat[:20]).max() < 1e-12 and np.allclose(hat[-1], push, rtol=1e-3)
    assert np.allclose(obs.compensation(), [0.5, -0.5])  # capped
    assert np.allclose(obs.time_constants_s(q, dq), T)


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
