"""The computed-torque tracker (common/control/computed_torque.py) and the model's inverse dynamics
(common/physics/pinocchio_model.py): ID matches MuJoCo's own, and the tracker's torque on a MuJoCo
simulation of the same arm gives the designed error dynamics ë + K_d ė + K_p e = 0."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from common.config.scenario import bundled_models_dir
from common.control.computed_torque import ComputedTorque, ComputedTorqueConfig
from common.control.tracker import TRACKERS, Demand, TrackerContext
from common.errors import ConfigError
from common.physics.mujoco_plant import MujocoPlant
from common.physics.pinocchio_model import PinocchioModel

PLANAR = bundled_models_dir() / "planar2dof.xml"
FR3 = bundled_models_dir() / "fr3.xml"
TS = 0.001


@pytest.fixture(scope="module")
def planar() -> PinocchioModel:
    return PinocchioModel(PLANAR, "tool")


def _tracker(model, **cfg) -> ComputedTorque:
    return TRACKERS["computed_torque"].build(ComputedTorqueConfig(**cfg), TrackerContext(model, None, TS, np.inf))


def _mujoco_id(path, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's inverse dynamics without gravity (mj_inverse's qfrc_inverse less g(q) at rest) and M(q).
    Constraints are off: the FR3's joint friction loss is a constraint, not in the model's ID."""
    m = mujoco.MjModel.from_xml_path(str(path))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.qacc[:] = q, dq, ddq
    mujoco.mj_inverse(m, d)
    full = d.qfrc_inverse.copy()
    d.qvel[:], d.qacc[:] = 0.0, 0.0
    mujoco.mj_inverse(m, d)
    gravity = d.qfrc_inverse.copy()  # at rest with no acceleration: g(q) alone
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return full - gravity, M


@pytest.mark.parametrize("path", [PLANAR, FR3], ids=["planar2dof", "fr3"])
def test_inverse_dynamics_matches_mujoco(path) -> None:
    model = PinocchioModel(path, "tool")
    rng = np.random.default_rng(7)
    assert model.n == (2 if path == PLANAR else 7)
    for _ in range(10):
        q, dq, ddq = rng.uniform(-1.5, 1.5, size=(3, model.n))
        want, M = _mujoco_id(path, q, dq, ddq)
        np.testing.assert_allclose(model.inverse_dynamics(q, dq, ddq), want, rtol=1e-9, atol=1e-9)
        # linear in ddq through M(q), armature included; the rest is C(q, dq) dq + D dq, no gravity
        no_acc = model.inverse_dynamics(q, dq, np.zeros(model.n))
        np.testing.assert_allclose(model.inverse_dynamics(q, dq, ddq) - no_acc, M @ ddq, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(model.inverse_dynamics(q, np.zeros(model.n), np.zeros(model.n)), 0.0, atol=1e-12)


def test_inverse_dynamics_holds_the_damping_and_leaves_gravity_out(planar: PinocchioModel) -> None:
    q = np.array([0.6, -1.2])
    dq = np.array([1.0, -2.0])
    zero = np.zeros(2)
    # at q = (0.6, -1.2) the arm's weight is far from zero, yet at rest ID is zero: gravity is the plant's
    assert np.abs(MujocoPlant(PLANAR, "tool").gravity()).max() > 1.0
    assert not planar.inverse_dynamics(q, zero, zero).any()
    # C(q, dq) dq is even in dq, D dq odd: the odd part is the MJCF's damping 0.5 N·m·s/rad per joint
    odd = (planar.inverse_dynamics(q, dq, zero) - planar.inverse_dynamics(q, -dq, zero)) / 2
    np.testing.assert_allclose(odd, 0.5 * dq, rtol=0, atol=1e-12)
    even = (planar.inverse_dynamics(q, dq, zero) + planar.inverse_dynamics(q, -dq, zero)) / 2
    assert np.abs(even).max() > 0.01  # the Coriolis and centrifugal terms are there too


def _track(model, tracker, target, steps: int) -> np.ndarray:
    """Run the tracker on a MuJoCo plant of the planar arm from its home keyframe at rest; the error
    q_ref - q [rad] at the end of each step, shape (steps, n). ``target(t)`` gives (q_ref, dq_ref,
    ddq_ref) at t [s]."""
    plant = MujocoPlant(PLANAR, "tool")
    errors = np.empty((steps, model.n))
    for k in range(steps):
        plant.sense()
        q_ref, dq_ref, ddq_ref = target(k * TS)
        plant.apply(tracker.compute(plant.q, plant.dq, Demand.of_positions(q_ref, dq_ref, ddq_ref)))
        errors[k] = target((k + 1) * TS)[0] - plant.q
    assert plant.saturated_steps == 0  # within the motors' limits: the law, not a clamp, is tested
    return errors


def test_the_tracker_drives_the_arm_to_a_constant_target_with_the_designed_dynamics(planar) -> None:
    tracker = _tracker(planar)
    e0 = np.array([0.2, -0.2])
    home = MujocoPlant(PLANAR, "tool").q
    zero = np.zeros(2)
    errors = _track(planar, tracker, lambda t: (home + e0, zero, zero), 1000)
    assert np.abs(errors[-1]).max() < 1e-3  # [rad] after 1 s
    # K_p = 400, K_d = 40: critically damped at 20 rad/s, e(t) = e0 (1 + 20 t) exp(-20 t); a model
    # without the damping, or with gravity, would leave it (by ~0.02 rad, or not converge at all)
    t = np.arange(1, 1001) * TS
    designed = np.outer((1 + 20 * t) * np.exp(-20 * t), e0)
    assert np.abs(errors - designed).max() < 5e-3


def test_the_tracker_follows_a_moving_target(planar) -> None:
    tracker = _tracker(planar, kp=(400.0, 900.0), kd=(40.0, 60.0))  # per-joint gains
    home = MujocoPlant(PLANAR, "tool").q
    w = 2 * np.pi * 0.5
    a = np.array([0.3, -0.2])

    def target(t):  # from home at rest, as the arm starts
        return home + a * (1 - np.cos(w * t)), a * w * np.sin(w * t), a * w * w * np.cos(w * t)

    errors = _track(planar, tracker, target, 1500)
    assert np.abs(errors).max() < 1e-3  # it starts on the target: no transient to wait out
    assert np.abs(target(1.0)[0] - home).max() > 0.3  # while the target moves 0.6 rad


class _IdentityModel:
    """A fake model whose inverse dynamics is the acceleration itself: the tracker's law shows bare."""

    n = 2

    def inverse_dynamics(self, q, dq, ddq):
        return np.array(ddq, dtype=float)


def test_the_law_is_ddq_ref_plus_kd_times_velocity_error_plus_kp_times_position_error() -> None:
    tracker = _tracker(_IdentityModel(), kp=(100.0, 4.0), kd=(20.0,))
    q, dq = np.array([0.1, 0.2]), np.array([1.0, -1.0])
    q_ref, dq_ref, ddq_ref = np.array([0.3, 0.1]), np.array([0.5, 0.0]), np.array([2.0, 3.0])
    demand = Demand.of_positions(q_ref, dq_ref, ddq_ref)
    tau = tracker.compute(q, dq, demand)
    np.testing.assert_allclose(tau, ddq_ref + 20.0 * (dq_ref - dq) + np.array([100.0, 4.0]) * (q_ref - q))
    tracker.reset()  # stateless
    assert np.array_equal(tracker.compute(q, dq, demand), tau)
    assert not tracker.compute(q, dq, Demand.of_positions(q, dq, np.zeros(2))).any()  # on target: nothing to correct


@pytest.mark.parametrize("cfg, message", [
    ({"kp": (1.0, 2.0, 3.0)}, r"teleop.tracker.kp needs 1 or 2 values, got 3"),
    ({"kd": (1.0, 2.0, 3.0, 4.0)}, r"teleop.tracker.kd needs 1 or 2 values, got 4"),
])
def test_gains_of_the_wrong_length_raise(planar, cfg, message) -> None:
    with pytest.raises(ConfigError, match=message):
        _tracker(planar, **cfg)
    with pytest.raises(ConfigError, match="needs 1 or 2 values"):
        _tracker(_IdentityModel(), **cfg)


@pytest.mark.parametrize("cfg", [{"kp": ()}, {"kp": (0.0,)}, {"kd": (-1.0,)}, {"kp": (float("nan"),)},
                                 {"kd": (1.0, float("inf"))}])
def test_gains_that_are_not_positive_and_finite_raise(cfg) -> None:
    with pytest.raises(ConfigError, match="must be one or more values > 0 and finite"):
        ComputedTorqueConfig(**cfg)


def test_the_tracker_is_registered_with_its_config() -> None:
    plugin = TRACKERS["computed_torque"]
    assert plugin.config is ComputedTorqueConfig and plugin.build is ComputedTorque
    cfg = ComputedTorqueConfig()
    assert cfg.kd[0] == pytest.approx(2 * np.sqrt(cfg.kp[0]))  # the default is critically damped
