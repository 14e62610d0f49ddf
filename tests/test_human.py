"""The simulated human (operator_node/human.py) on a point master, a unit inertia per joint (ddq = tau_h)
integrated with semi-implicit Euler: it reaches a move's target, an open hand applies nothing, a re-grasp
does not jump, the saturation, the muscle lag's exact step response, a seeded bounded tremor, the energy
sum, and the config checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.config.build import build
from common.errors import ConfigError, LocalError
from common.config.human import HumanConfig
from operator_node.human import Human

TS = 1e-3  # [s]


def _drive(human: Human, duration_s: float, q0: np.ndarray, push: np.ndarray | None = None
           ) -> dict[str, np.ndarray]:
    """Run ``human`` on a unit-inertia master from rest at ``q0`` [rad] for ``duration_s`` [s]; ``push``
    [N·m], shape (steps, n), is an extra torque on the master (another hand, not the human's)."""
    q, dq = np.array(q0, dtype=float), np.zeros_like(q0)
    steps = round(duration_s / TS)
    out: dict[str, list] = {"t": [], "q": [], "dq": [], "tau": [], "q_target": [], "grip": []}
    for k in range(steps):
        t = k * TS
        tau = human.step(t, q, dq)
        for key, value in (("t", t), ("q", q), ("dq", dq), ("tau", tau), ("q_target", human.q_target),
                           ("grip", human.grip)):
            out[key].append(np.copy(value))
        dq = dq + TS * (tau + (0.0 if push is None else push[k]))
        q = q + TS * dq
    return {key: np.array(v) for key, v in out.items()}


def _human(n: int = 2, **kw) -> Human:
    return Human(build(HumanConfig, kw), n, TS)


def test_the_hand_brings_the_master_to_a_moves_target() -> None:
    target = np.array([0.5, -0.3])
    human = _human(script=[{"t": 0.2, "kind": "move", "q": list(target), "duration_s": 1.0}])
    run = _drive(human, 3.0, np.array([0.1, 0.2]))
    np.testing.assert_allclose(run["q_target"][0], [0.1, 0.2])  # anchored where the master starts
    np.testing.assert_allclose(run["q_target"][-1], target)
    assert np.abs(run["q"][-1] - target).max() < 1e-3
    assert np.abs(run["dq"][-1]).max() < 1e-2


def test_the_energy_is_the_sum_of_ts_tau_dq() -> None:
    human = _human(tremor_nm=0.3, lag_s=0.02, script=[
        {"t": 0.0, "kind": "move", "q": [0.4, 0.1], "duration_s": 0.5},
        {"t": 0.6, "kind": "sine", "amplitude_rad": 0.1, "frequency_hz": 1.5, "duration_s": 1.0}])
    run = _drive(human, 2.0, np.zeros(2))
    assert human.energy_J == pytest.approx(TS * float(np.sum(run["tau"] * run["dq"])), rel=1e-12)
    assert abs(human.energy_J) > 1e-3


def test_a_sine_oscillates_about_the_target_and_then_holds() -> None:
    human = _human(n=1, script=[{"t": 0.5, "kind": "sine", "amplitude_rad": 0.2, "frequency_hz": 2.0,
                                 "duration_s": 1.1}])
    run = _drive(human, 2.0, np.array([0.3]))
    t, qt = run["t"], run["q_target"][:, 0]
    during = (t >= 0.5) & (t < 1.6)
    np.testing.assert_allclose(qt[during], 0.3 + 0.2 * np.sin(2 * np.pi * 2.0 * (t[during] - 0.5)), atol=1e-12)
    np.testing.assert_allclose(qt[t >= 1.6], 0.3 + 0.2 * np.sin(2 * np.pi * 2.0 * 1.1), atol=1e-12)


def test_a_move_that_cuts_a_move_keeps_the_target_smooth() -> None:
    human = _human(n=1, script=[{"t": 0.0, "kind": "move", "q": [1.0], "duration_s": 1.0},
                                {"t": 0.4, "kind": "move", "q": [-0.5], "duration_s": 1.0}])
    run = _drive(human, 2.0, np.zeros(1))
    steps = np.abs(np.diff(run["q_target"][:, 0]))
    assert steps.max() < 3e-3  # no jump: at most a step's worth of the peak speed
    assert run["q_target"][-1, 0] == pytest.approx(-0.5, abs=1e-12)


def test_an_open_hand_applies_no_torque() -> None:
    human = _human(tremor_nm=0.5, lag_s=0.03, script=[
        {"t": 0.0, "kind": "move", "q": [0.5, 0.5], "duration_s": 1.0}, {"t": 0.5, "kind": "release"}])
    run = _drive(human, 1.5, np.zeros(2))
    t = run["t"]
    assert run["grip"][t < 0.5].min() == 1.0 and run["grip"][t >= 0.7].max() == 0.0  # ramped over 0.2 s
    assert np.all(np.diff(run["grip"][t >= 0.5]) <= 0)
    assert np.all(run["tau"][t >= 0.7] == 0.0)
    np.testing.assert_allclose(run["q_target"][t >= 0.7], run["q"][t >= 0.7])  # released: tracks the master


def test_a_regrasp_holds_the_current_pose_without_a_torque_jump() -> None:
    human = _human(script=[{"t": 0.0, "kind": "move", "q": [0.3, -0.2], "duration_s": 0.8},
                           {"t": 1.5, "kind": "release"}, {"t": 2.5, "kind": "grasp"}])
    steps = round(5.0 / TS)
    push = np.zeros((steps, 2))
    push[1800:2000] = [2.0, -1.0]  # someone else moves the device while the hand is open
    run = _drive(human, 5.0, np.zeros(2), push)
    t, tau = run["t"], run["tau"]
    k = int(np.searchsorted(t, 2.5))
    assert np.abs(run["dq"][k]).max() > 0.1  # the device still coasts at the grasp
    np.testing.assert_allclose(run["q_target"][k], run["q"][k], rtol=0, atol=0)  # anchored where it is
    assert np.abs(tau[k]).max() < 1e-12 and np.abs(tau[k + 1]).max() < 1e-4  # the grip starts from 0
    # and rises smoothly: per step, a hundredth of the jump of a hand that grasped back at its old target
    old_jump = 150.0 * np.abs(run["q_target"][k - 1200] - run["q"][k]).max()
    assert old_jump > 10.0 and np.abs(np.diff(tau[k - 10:], axis=0)).max() < 0.01 * old_jump
    np.testing.assert_allclose(run["q_target"][-1], run["q"][k], atol=1e-15)  # the anchor holds
    assert np.abs(run["q"][-1] - run["q"][k]).max() < 0.1  # the hand stops the device near it


def test_the_saturation_clips_each_joint() -> None:
    human = _human(max_torque_nm=1.0, script=[{"t": 0.0, "kind": "move", "q": [2.0, -2.0], "duration_s": 0.2}])
    run = _drive(human, 1.0, np.zeros(2))
    assert np.abs(run["tau"]).max() == 1.0
    assert np.any(run["tau"][:, 0] == 1.0) and np.any(run["tau"][:, 1] == -1.0)


def test_the_muscle_lag_is_a_first_order_step_response() -> None:
    lag_s = 0.05
    human, direct = _human(n=1, k_h=1.0, b_h=0.0, lag_s=lag_s), _human(n=1, k_h=1.0, b_h=0.0)
    human.step(0.0, np.zeros(1), np.zeros(1))  # the hand anchors at 0; the master then sits at -1
    direct.step(0.0, np.zeros(1), np.zeros(1))
    lagged = np.array([human.step(k * TS, -np.ones(1), np.zeros(1))[0] for k in range(1, 201)])
    assert direct.step(TS, -np.ones(1), np.zeros(1))[0] == 1.0  # without a lag: at once
    assert lagged[0] == 0.0  # with one: nothing yet at the step
    n = round(lag_s / TS)
    assert abs(lagged[n] - (1.0 - math.exp(-1.0))) < 1e-9  # at lag_s after the step
    np.testing.assert_allclose(lagged, 1.0 - np.exp(-np.arange(200) * TS / lag_s), rtol=0, atol=1e-12)


def test_the_tremor_is_seeded_bounded_and_in_its_band() -> None:
    def tremor(seed: int) -> np.ndarray:
        human = _human(k_h=0.0, b_h=0.0, tremor_nm=0.5, seed=seed)
        return np.array([human.step(k * TS, np.zeros(2), np.zeros(2)) for k in range(4000)])

    a, b = tremor(1), tremor(2)
    np.testing.assert_array_equal(a, tremor(1))
    assert np.abs(a - b).max() > 0.1
    assert np.abs(a).max() <= 0.5 and np.abs(a).max() > 0.2
    assert not np.allclose(a[:, 0], a[:, 1])  # each joint its own
    spectrum = np.abs(np.fft.rfft(a[:, 0]))
    hz = np.fft.rfftfreq(a.shape[0], TS)
    assert 8.0 <= hz[np.argmax(spectrum)] <= 12.0
    assert spectrum[(hz < 6.0) | (hz > 14.0)].max() < 0.1 * spectrum.max()


def test_a_human_is_built_from_plain_dicts() -> None:
    cfg = build(HumanConfig, {"k_h": [100, 120], "max_torque_nm": math.inf, "script": [
        {"t": 0, "kind": "move", "q": [0.5, 0.1], "duration_s": 1},
        {"t": 2, "kind": "sine", "amplitude_rad": 0.1, "frequency_hz": 1, "duration_s": 2},
        {"t": 5, "kind": "release"}, {"t": 6, "kind": "grasp"}, {"t": 6, "kind": "hold"}]})
    assert cfg.k_h == (100.0, 120.0) and cfg.script[1].amplitude_rad == (0.1,)
    assert [s.kind for s in cfg.script] == ["move", "sine", "release", "grasp", "hold"]
    np.testing.assert_array_equal(Human(cfg, 2, TS).k_h, [100.0, 120.0])


@pytest.mark.parametrize("table, message", [
    ({"script": [{"t": 0, "kind": "jump"}]}, "choose one of: move, sine, hold, release, grasp"),
    ({"script": [{"t": 0, "kind": "mvoe"}]}, "did you mean 'move'"),
    ({"script": [{"t": 1, "kind": "hold"}, {"t": 0.5, "kind": "hold"}]}, "times must not decrease"),
    ({"script": [{"t": 0, "kind": "move", "q": [1.0]}]}, "duration_s = 0.0 must be > 0"),
    ({"script": [{"t": 0, "kind": "move", "duration_s": 1}]}, "needs a target"),
    ({"script": [{"t": 0, "kind": "hold", "q": [1.0]}]}, "a hold segment .* takes only t and kind"),
    ({"script": [{"t": 0, "kind": "sine", "q": [1.0], "frequency_hz": 1, "duration_s": 1, "amplitude_rad": 1}]},
     "q: a sine segment .* takes amplitude_rad, frequency_hz, duration_s"),
    ({"script": [{"t": 0, "kind": "grasp"}]}, "holds the device already"),
    ({"script": [{"t": 0, "kind": "release"}, {"t": 1, "kind": "move", "q": [1.0], "duration_s": 1}]},
     "released .*grasp first"),
    ({"script": [{"t": 0, "kind": "release"}, {"t": 0.1, "kind": "grasp"}]}, "lasts grip_ramp_s = 0.2 s"),
    ({"script": [{"t": -1, "kind": "hold"}]}, "t = -1.0 must be >= 0"),
    ({"k_h": -1}, "k_h = .* >= 0"),
    ({"lag_s": -0.1}, "lag_s = -0.1 must be >= 0"),
    ({"max_torque_nm": 0}, "max_torque_nm = 0.0 must be > 0"),
    ({"tremor_hz": [12, 8]}, "tremor_hz"),
    ({"seed": -3}, "seed = -3"),
])
def test_bad_configs(table: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        build(HumanConfig, table)


def test_shapes_must_match_the_joints() -> None:
    with pytest.raises(ConfigError, match=r"script\[0\] \(move at t = 0.0 s\): q has 3 values, need one per joint"):
        _human(n=2, script=[{"t": 0, "kind": "move", "q": [1, 2, 3], "duration_s": 1}])
    with pytest.raises(ConfigError, match="amplitude_rad needs 1 value or one per joint"):
        _human(n=2, script=[{"t": 0, "kind": "sine", "amplitude_rad": [1, 2, 3], "frequency_hz": 1,
                             "duration_s": 1}])
    with pytest.raises(ConfigError, match="b_h needs 1 value or one per joint"):
        _human(n=2, b_h=[1, 2, 3])


def test_misuse() -> None:
    with pytest.raises(LocalError, match="ts must be > 0"):
        Human(HumanConfig(), 2, 0.0)
    with pytest.raises(LocalError, match="n >= 1"):
        Human(HumanConfig(), 0, TS)
    human = _human()
    human.step(1.0, np.zeros(2), np.zeros(2))
    with pytest.raises(LocalError, match="before the last step"):
        human.step(0.5, np.zeros(2), np.zeros(2))
