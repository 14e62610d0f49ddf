"""Our FR3 model: MuJoCo against Pinocchio, the scene and start pose, limits, the impedance controller,
and a short closed-loop run through a 160 ms RTT channel."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings, strategies as st

from cloud_node.controllers.cartesian_impedance import CartesianImpedance
from common.physics.pinocchio_model import PinocchioModel
from common.config.scenario import bundled_models_dir
from common.config.load import load_scenario
from common.physics.mujoco_plant import MujocoPlant
from tdpa.lockstep import simulate

FR3 = bundled_models_dir() / "fr3.xml"
SCENE = bundled_models_dir() / "fr3_scene.xml"
START = np.array([0, 0.29470954686707, 0, -2.00553577692941, 0, 2.30024532379648, -0.785398163397451])


@pytest.fixture(scope="module")
def models():
    m = mujoco.MjModel.from_xml_path(str(FR3))
    return m, mujoco.MjData(m), pin.buildModelFromMJCF(str(FR3))


def test_structure_names_limits_and_options(models) -> None:
    m, d, pm = models
    assert m.nq == m.nv == m.nu == 7 and pm.nq == 7
    assert [m.joint(i).name for i in range(7)] == [f"joint{i}" for i in range(1, 8)]
    assert [m.body(i).name for i in range(1, 9)] == [f"link{i}" for i in range(8)]
    np.testing.assert_array_equal(m.body("link0").pos, 0.0)
    np.testing.assert_allclose(m.site("flange").pos, [0, 0, 0.107])
    assert m.site("flange").bodyid[0] == m.body("link7").id
    np.testing.assert_array_equal(m.actuator_ctrlrange[:, 1], [87, 87, 87, 87, 12, 12, 12])
    assert m.opt.timestep == 0.001 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(m.body_mass[1:], [2.3966, 2.92747, 2.93554, 2.2449, 2.6156, 2.32712, 1.81704, 0.62714])
    np.testing.assert_allclose(m.dof_frictionloss, [1.137] * 4 + [0.763, 0.44, 0.248])


def test_pinocchio_matches_mujoco_links_flange_and_mass_matrix(models) -> None:
    m, d, pm = models
    pd = pm.createData()
    rng = np.random.default_rng(7)
    frames = [f"link{i}" for i in range(8)]
    for _ in range(100):
        q = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        pin.forwardKinematics(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        for name in frames:
            pose = pd.oMf[pm.getFrameId(name)]
            np.testing.assert_allclose(pose.translation, d.body(name).xpos, atol=1e-9)
            np.testing.assert_allclose(pose.rotation, d.body(name).xmat.reshape(3, 3), atol=1e-9)
        for site in ("flange", "tool"):
            np.testing.assert_allclose(pd.oMf[pm.getFrameId(site)].translation, d.site(site).xpos, atol=1e-9)
        mass = pin.crba(pm, pd, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        mass_mj = np.zeros((7, 7))
        mujoco.mj_fullM(m, d, mass_mj)
        np.testing.assert_allclose(mass, mass_mj, atol=1e-9)


def test_robot_gravity_matches_pinocchio() -> None:
    plant = MujocoPlant(SCENE, "tool", keyframe="circle_start")
    pm = pin.buildModelFromMJCF(str(FR3))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(plant.model.jnt_range[:, 0], plant.model.jnt_range[:, 1])
        plant.data.qpos[:] = q
        np.testing.assert_allclose(plant.gravity(), pin.computeGeneralizedGravity(pm, pm.createData(), q), atol=1e-9)


def test_scene_start_pose_touches_the_table_pointing_down() -> None:
    plant = MujocoPlant(SCENE, "tool", keyframe="circle_start")
    np.testing.assert_allclose(plant.q, START)
    plant.sense()
    np.testing.assert_allclose(plant.tool, [0.6, 0.0, 0.21], atol=1e-9)
    z_axis = plant.data.site_xmat[plant.site_id].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(z_axis, [0, 0, -1], atol=1e-9)
    table = plant.model.geom("table")
    assert table.pos[2] + table.size[2] == pytest.approx(0.20)  # the table top
    assert plant.tip_geoms == {plant.model.geom("tool_tip").id}


def test_torque_rate_and_velocity_limits_bite_and_are_counted() -> None:
    plant = MujocoPlant(SCENE, "tool", keyframe="circle_start", rate_limit=1000.0,
                        velocity_limits=(2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26))
    plant.sense()
    g = plant.gravity().copy()
    plant.apply(np.full(7, 10.0))  # a 10 N·m step: only 1 N·m per 1 ms step gets through
    np.testing.assert_allclose(plant.data.ctrl, g + 1.0, atol=1e-12)
    assert plant.rate_limited_steps == 1
    plant.data.qvel[4] = 6.0
    plant.sense()
    assert plant.velocity_limited_steps == 1


def test_torque_bounds_pass_unchanged_and_the_limiter_energy_is_booked() -> None:
    plant = MujocoPlant(SCENE, "tool", keyframe="circle_start")
    plant.sense()
    lo, hi = plant.torque_bounds()
    np.testing.assert_allclose(lo + plant.gravity(), -plant.tau_limit)  # the limits less g(q)
    np.testing.assert_allclose(hi + plant.gravity(), plant.tau_limit)
    plant.apply(hi)
    assert plant.saturated_steps == 0 and plant.limiter_energy == 0.0
    plant = MujocoPlant(SCENE, "tool", keyframe="circle_start", rate_limit=1000.0)
    plant.sense()
    plant.data.qvel[0] = 2.0
    plant.apply(np.array([-5.0, 0, 0, 0, 0, 0, 0]))  # from rest: only -1 N·m gets through
    # the limiter applied 4 N·m more along +dq_1 than commanded: 4 N·m * 2 rad/s * 1 ms released
    assert plant.limiter_energy == pytest.approx(-8e-3) and plant.limiter_energy_min == pytest.approx(-8e-3)


def _controller(ts: float = 1e-3, overrides: tuple[str, ...] = ()) -> CartesianImpedance:
    cfg = load_scenario("fr3-circle", overrides=list(overrides)).controller
    return CartesianImpedance.from_config(cfg.params, PinocchioModel(FR3, "tool"), ts)


def test_posture_torque_lies_in_the_null_space() -> None:
    ctl = _controller()
    x0, _, _ = ctl.model.tool_kinematics(START)
    ctl.compute(START, np.zeros(7), x0, np.zeros(3))  # captures the posture and orientation
    q = START + np.array([0.3, 0.0, -0.2, 0.0, 0.1, 0.0, 0.0])
    x, _, jac = ctl.model.tool_kinematics(q)
    ctl.r_ref = ctl.model.tool_kinematics(q)[1]  # no orientation error: only the posture acts
    tau = ctl.compute(q, np.zeros(7), x, np.zeros(3))
    assert np.abs(tau).max() > 0.5 and ctl.gamma == 1.0
    np.testing.assert_allclose(jac @ tau, 0.0, atol=1e-6)  # no tool wrench from the posture


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), scale=st.floats(0.1, 2.0))
def test_impedance_controller_is_passive(seed: int, scale: float) -> None:
    """Energy delivered to the robot never exceeds what the controller's storage lost (fixed reference).

    Storage: ½ x~^T K_p x~ + ½ k_o theta² + tank. With every damper off the springs are lossless, so
    the projected posture spring, which is no potential, can only act on what the tank holds. The
    joints follow random smooth velocities; a fine step (0.1 ms) keeps the integration error small.
    """
    ts = 1e-4
    ctl = _controller(ts, ("controller.kd=[1e-9]", "controller.do=0", "controller.dn=0"))
    rng = np.random.default_rng(seed)
    x_ref = ctl.model.tool_kinematics(START)[0] + rng.uniform(-0.05, 0.05, 3)
    freq, phase = rng.uniform(0.5, 3.0, 7), rng.uniform(0, 2 * np.pi, 7)

    def storage(q: np.ndarray) -> float:
        x, rot, _ = ctl.model.tool_kinematics(q)
        e = x_ref - x
        theta = np.linalg.norm(pin.log3(ctl.r_ref @ rot.T))
        return 0.5 * e @ (ctl.k6[:3] * e) + 0.5 * ctl.k6[3] * theta**2 + ctl.tank

    q = START.copy()
    ctl.compute(q, np.zeros(7), x_ref, np.zeros(3))
    ctl.q_n = START + rng.uniform(-0.3, 0.3, 7)  # a posture error to drive the tank
    s0 = storage(q)
    delivered = euler = 0.0
    for k in range(5000):
        dq = scale * np.sin(freq * k * ts + phase)
        tau = ctl.compute(q, dq, x_ref, np.zeros(3))
        delivered += ts * float(dq @ tau)
        # explicit Euler on q: the springs' work, taken at the step's start, exceeds their potential's
        # drop by the curvature term 1/2 dq^T H dq ts^2 per step, H ~ J^T K J (Gauss-Newton)
        jdq = ctl._jac @ dq
        euler += 0.5 * ts * ts * float(jdq @ (ctl.k6 * jdq))
        q = q + ts * dq
    assert ctl.tank >= 0.0
    # measured: that excess is 0.72-1.05 times the Gauss-Newton term over 13 random cases; the
    # tolerance it had before (0.1 % of the energy exchanged) failed at slow motion (seed 21533, scale 0.125)
    assert delivered <= s0 - storage(q) + 1e-6 + 1.5 * euler


@pytest.mark.parametrize("variant", ["baseline", "modified"])
def test_short_fr3_run_at_160ms_is_stable_and_passive(variant: str) -> None:
    sc = load_scenario("fr3-circle", variant=variant,
                       overrides=["scenario.duration_s=2", "scenario.evaluation_start_s=0.5"])
    s = simulate(sc).summary
    assert s["stable"] and s["passivity_ok"]
    assert s["packets"]["up"]["lost"] > 0 and s["robot"]["pc_active_steps"] > 0
    assert s["contact_force_max_N"] > 0  # the tool touched the table
    assert s["final_error_m"] < 0.2


def test_no_tdpa_at_160ms_diverges() -> None:
    s = simulate(load_scenario("fr3-circle", variant="no-tdpa")).summary
    assert not s["stable"] and not s["passivity_ok"] and s["sim_time_s"] < 5
