"""Channel schemes as plugins: a scheme is two sides behind a small interface and one ``register``;
the cores never ask which scheme they hold."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cloud_node.core import CloudCore
from common.channel import SCHEMES, Scheme, register
from common.channel.energy import EnergyCloudSide, EnergyRobotSide
from common.config import load_scenario
from common.envelope import lockstep_security
from common.errors import ConfigError
from common.passivity_port import PassivityPort
from robot_node.core import RobotCore
from tdpa.lockstep import simulate


class _Echo:
    """A side that passes everything through its parent but counts the steps: a third scheme."""

    def __init__(self, inner) -> None:
        self.inner, self.port, self.steps = inner, inner.port, 0
        self.requires = getattr(inner, "requires", ())

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def step(self, dq, tau_bounds):
        self.steps += 1
        return self.inner.step(dq, tau_bounds)

    def flow(self, dq_rd, q_rd, q_c, tau_c):
        self.steps += 1
        return self.inner.flow(dq_rd, q_rd, q_c, tau_c)


@pytest.fixture
def counting_scheme():
    energy = SCHEMES["energy"]
    register(Scheme("counting", robot=lambda *a: _Echo(energy.robot(*a)), cloud=lambda *a: _Echo(energy.cloud(*a)),
                    drift_method=energy.drift_method))
    yield "counting"
    del SCHEMES["counting"]


def test_a_registered_scheme_runs_in_both_cores_without_touching_them(planar, counting_scheme) -> None:
    short = dataclasses.replace(planar, scenario=dataclasses.replace(planar.scenario, duration_s=1.0))
    base = simulate(short)
    sc = dataclasses.replace(short, tdpa=dataclasses.replace(short.tdpa, scheme=counting_scheme))
    steps = {}
    run = simulate(sc, on_step=lambda k, robot, cloud: steps.update(robot=robot.side.steps, cloud=cloud.side.steps))
    assert steps["robot"] > 800 and steps["cloud"] > 800  # every active step went through the plugin
    for name, values in base.log.arrays.items():  # the energy scheme's arithmetic, through the plugin seam
        assert np.array_equal(values, run.log.arrays[name], equal_nan=True), name


def test_the_bundled_schemes_build_their_own_sides(planar) -> None:
    sec = lockstep_security(0)
    robot = RobotCore.from_scenario(planar, np.array([0.1, 0.1]), sec, session=1)
    assert isinstance(robot.side, EnergyRobotSide) and isinstance(robot.port, PassivityPort)
    assert isinstance(CloudCore.from_scenario(planar, sec, session=2).side, EnergyCloudSide)
    wave = load_scenario("planar-fig5", overrides=["tdpa.scheme=wave"])
    assert type(RobotCore.from_scenario(wave, np.array([0.1, 0.1]), sec, session=1).side).__name__ == "WaveRobotSide"


def test_a_controller_without_what_the_scheme_reads_is_refused_when_the_core_is_built(planar) -> None:
    class Bare:
        x = np.zeros(3)

        def compute(self, q, dq, x_ref, xd_ref):
            return np.zeros(2)

        def reset(self) -> None: ...

    cloud = CloudCore.from_scenario(load_scenario("planar-fig5", overrides=["tdpa.scheme=wave"]),
                                    lockstep_security(0), session=2)
    with pytest.raises(ConfigError, match="lacks damping_matrix, which the WaveCloudSide needs"):
        CloudCore(n_dof=2, ts_s=1e-3, side=cloud.side, drift=cloud.drift, controller=Bare(),
                  reference=cloud.reference, security=lockstep_security(0), session=3, config=cloud.envelope.config)
