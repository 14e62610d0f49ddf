"""The MuJoCo plant and the Pinocchio model of the same MJCF."""

from __future__ import annotations

import numpy as np
import pytest

from common.physics.pinocchio_model import PinocchioModel
from common.config.scenario import bundled_models_dir
from common.errors import ConfigError
from common.physics.mujoco_plant import MujocoPlant

PLANAR = bundled_models_dir() / "planar2dof.xml"


def test_gravity_compensation_holds_the_arm_still() -> None:
    plant = MujocoPlant(PLANAR, "tool")
    q0 = plant.q
    for _ in range(2000):
        plant.sense()
        plant.apply(np.zeros(plant.n))
    plant.sense()
    np.testing.assert_allclose(plant.q, q0, atol=1e-6)
    assert np.abs(plant.dq).max() < 1e-6


def test_without_compensation_the_arm_falls() -> None:
    plant = MujocoPlant(PLANAR, "tool")
    z0 = plant.tool[2]
    for _ in range(300):
        plant.sense()
        plant.apply(-plant.gravity().copy())  # cancel our compensation: gravity acts
    plant.sense()
    assert plant.tool[2] < z0 - 0.05


def test_torque_limits_clamp_and_are_counted() -> None:
    plant = MujocoPlant(PLANAR, "tool")
    plant.sense()
    plant.apply(np.array([500.0, 0.0]))
    assert plant.saturated_steps == 1
    assert abs(plant.data.ctrl[0]) == pytest.approx(50.0)


def test_pinocchio_matches_mujoco_kinematics() -> None:
    plant, pin_model = MujocoPlant(PLANAR, "tool"), PinocchioModel(PLANAR, "tool")
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, plant.n)
        plant.data.qpos[:] = q
        plant.sense()
        x, _, jac = pin_model.tool_kinematics(q)
        np.testing.assert_allclose(x, plant.tool, atol=1e-9)
        jac_mj = np.zeros((3, plant.n))
        import mujoco

        mujoco.mj_jacSite(plant.model, plant.data, jac_mj, None, plant.site_id)
        np.testing.assert_allclose(jac[:3], jac_mj, atol=1e-9)


def test_bad_model_and_site_are_config_errors(tmp_path) -> None:
    with pytest.raises(ConfigError, match="sites: tool"):
        MujocoPlant(PLANAR, "flange")
    with pytest.raises(ConfigError, match="not a Pinocchio frame"):
        PinocchioModel(PLANAR, "flange")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ConfigError, match="MuJoCo cannot load it"):
        MujocoPlant(broken, "tool")
