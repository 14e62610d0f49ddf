"""Both nodes agree on what they must share or refuse each other: every frame carries a digest of the
scheme, joints, period, model and the scheme's parameters (common/wire/shared_config.py)."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from cloud_node.core import CloudCore
from common.config.load import load_scenario
from common.wire.envelope import lockstep_security
from common.runtime.runlog import load
from common.wire.shared_config import SharedConfig, describe
from nodes import summary, tdpa
from robot_node.core import RobotCore
from common.physics.mujoco_plant import MujocoPlant

SEC = lockstep_security(0)


def _pair(robot_scenario: str, cloud_scenario: str, *cloud_sets: str, steps: int = 500) -> tuple[RobotCore, CloudCore]:
    """The two cores and the robot's plant, stepped together on virtual time with direct delivery;
    asserts that the robot applied only its local damping throughout."""
    robot_sc, cloud_sc = load_scenario(robot_scenario), load_scenario(cloud_scenario, overrides=list(cloud_sets))
    plant = MujocoPlant.from_scenario(robot_sc)
    robot = RobotCore.from_scenario(robot_sc, plant.damping, SEC, session=1)
    cloud = CloudCore.from_scenario(cloud_sc, SEC, session=2)
    down: list[bytes] = []
    for k in range(steps):
        plant.sense()
        step = robot.step(now_ns=k * 1_000_000, inbox=down, q=plant.q, dq=plant.dq, tau_bounds=plant.torque_bounds())
        assert np.array_equal(step.tau, -robot.safe_damping * plant.dq)
        plant.apply(step.tau)
        down = cloud.step(now_ns=k * 1_000_000, inbox=step.outbox).outbox
    return robot, cloud


def test_a_robot_and_a_cloud_of_another_scheme_refuse_each_other() -> None:
    robot, cloud = _pair("fr3-circle", "fr3-circle", "tdpa.scheme=wave")
    assert robot.state == "waiting" and not cloud.started  # no session, no command, no torque of the cloud
    assert cloud.rx.counters.config_mismatch == 500 and cloud.rx.counters.fresh == 0
    assert cloud.rx.mismatch.startswith("scheme: cloud wave, robot energy")
    # the cloud's refusals, one per state, carry its digest: the robot counts them a cycle later
    assert robot.rx.counters.config_mismatch == 499 and robot.rx.counters.fresh == 0
    assert robot.rx.mismatch.startswith("scheme: robot energy, cloud wave")


def test_a_planar_cloud_and_an_fr3_robot_refuse_each_other() -> None:
    robot, cloud = _pair("fr3-circle", "planar-fig5")
    assert robot.state == "waiting" and not cloud.started
    assert cloud.rx.counters.config_mismatch == 500  # authenticated first: not oversize, not malformed
    assert "n_dof: cloud 2, robot 7" in cloud.rx.mismatch and "model:" in cloud.rx.mismatch
    assert robot.rx.counters.config_mismatch == 499 and "n_dof: robot 7, cloud 2" in robot.rx.mismatch


def test_the_digest_names_each_difference() -> None:
    fr3 = SharedConfig.of(load_scenario("fr3-circle"), 7)
    assert describe(fr3.digest(), fr3.digest(), "robot", "cloud") == "no difference"
    faster = SharedConfig.of(load_scenario("fr3-circle", overrides=["scenario.ts_s=0.002"]), 7)
    assert describe(fr3.digest(), faster.digest(), "robot", "cloud") == "ts: robot 1000 us, cloud 2000 us"
    b = SharedConfig.of(load_scenario("fr3-circle", overrides=["tdpa.scheme=wave", "tdpa.wave.b=3.0"]), 7)
    b2 = SharedConfig.of(load_scenario("fr3-circle", overrides=["tdpa.scheme=wave", "tdpa.wave.b=4.0"]), 7)
    assert describe(b.digest(), b2.digest(), "robot", "cloud").startswith("scheme parameters:")
    # what the nodes need not share does not enter it: gains, the reference, the network, the variant
    other = SharedConfig.of(load_scenario("fr3-circle", variant="baseline",
                                          overrides=["controller.kp=[100.0]", "netem.up.delay_ms=5"]), 7)
    assert other == fr3


@pytest.mark.realtime
@pytest.mark.parametrize("cloud_args, differs, robot_differs", [
    (["fr3-circle", "--set", "tdpa.scheme=wave"], "scheme: cloud wave, robot energy", "scheme: robot energy, cloud wave"),
    (["planar-fig5"], "n_dof: cloud 2, robot 7", "n_dof: robot 7, cloud 2"),
], ids=["wave-cloud", "planar-cloud"])
def test_real_nodes_that_differ_refuse_each_other(cloud_args: list[str], differs: str, robot_differs: str, tmp_path,
                                                    free_base, key_file) -> None:
    base = free_base()
    common = ["--key-file", str(key_file), "--duration", "2", "--set", "scenario.evaluation_start_s=1.0"]
    cloud = subprocess.Popen(tdpa("cloud", *cloud_args, "--bind", f"127.0.0.1:{base + 1}", "--peer",
                                  f"127.0.0.1:{base}", "--out", str(tmp_path / "cloud"), *common),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    robot = subprocess.run(tdpa("robot", "fr3-circle", "--bind", f"127.0.0.1:{base}", "--peer",
                                f"127.0.0.1:{base + 1}", "--out", str(tmp_path / "robot"), *common),
                           capture_output=True, text=True, timeout=120)
    _, cloud_err = cloud.communicate(timeout=120)
    assert robot.returncode == 0 and cloud.returncode == 0, (robot.stderr, cloud_err)
    r, c = summary(tmp_path / "robot"), summary(tmp_path / "cloud")
    assert not r["session"]["established"] and r["safe_mode"]["entered"] == 0 and r["stable"]
    assert not c["session"]["established"] and c["packets"]["config_mismatch"] > 0 and c["packets"]["fresh"] == 0
    assert c["ended"] == "no robot within the duration" and r["packets"]["fresh"] == 0
    assert differs in c["packets"]["config_mismatch_detail"]
    lines = [line for line in cloud_err.splitlines() if "configuration differs" in line]
    assert len(lines) == 1 and differs in lines[0]  # said once
    assert r["packets"]["config_mismatch"] > 0 and robot_differs in r["packets"]["config_mismatch_detail"]
    lines = [line for line in robot.stderr.splitlines() if "configuration differs" in line]
    assert len(lines) == 1 and robot_differs in lines[0]
    log = load(tmp_path / "robot")
    assert (log["tau_r"] == -5.0 * log["dq_r"]).all()  # local damping only, the whole run
