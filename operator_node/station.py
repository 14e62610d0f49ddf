"""The operator station as a carrier steps it each period: the master device (MuJoCo, gravity compensated
locally), the simulated human's hand on it, and the operator core; the lockstep loop and the operator
node's runner both step this, so the human is stepped outside the core and deterministically.

The human follows the mode protocol (docs/SHARED_CONTROL.md): it lets go when the operator asks for the
autonomous mode, and grasps the device where it is when the slave acknowledges tele-operation again.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

from common.config.scenario import Scenario
from common.control.mode import Mode
from common.errors import ConfigError
from common.physics.mujoco_plant import MujocoPlant
from common.runtime.records import MasterRecord
from common.wire.envelope import Security
from operator_node.core import OperatorCore
from operator_node.human import Human


class StationStep(NamedTuple):
    """outbox: datagrams to send; record: the cycle's MasterRecord."""

    outbox: list[bytes]
    record: MasterRecord


class OperatorStation:
    """``scenario``'s master (``teleop.master_model``), human (``teleop.human``) and core; ``security``,
    ``session``: the core's packet authentication and session id (``teleop.master_observer`` estimates the hand's
    torque); ``n_dof``: the slave's joints, checked
    against the master's when given (a slave of another count refuses the master's packets anyway: the
    joints are in the configuration digest)."""

    def __init__(self, scenario: Scenario, security: Security, session: int, n_dof: int | None = None) -> None:
        t = scenario.teleop
        self.plant = MujocoPlant(scenario.master_path(), scenario.robot.site, keyframe=t.master_keyframe,
                                 keyframe_key="teleop.master_keyframe")
        if n_dof is not None and self.plant.n != n_dof:
            raise ConfigError(f"teleop.master_model has {self.plant.n} joints, the slave {n_dof}")
        n_dof = self.plant.n
        self.core = OperatorCore.from_scenario(scenario, n_dof, security, session)
        self.human = Human(t.human, n_dof, scenario.scenario.ts_s)
        self.observer = t.master_observer.build(scenario.observer_arm(master=True), scenario.scenario.ts_s)
        self.pending = list(t.switch)  # the scripted requests still to make

    def request(self, mode: Mode | str, t_s: float) -> bool:
        """Ask for ``mode`` at ``t_s`` [s] (a script's request or the control socket's): the hand lets go
        at once for the autonomous mode. False if that mode is asked already."""
        if not self.core.request(mode):
            return False
        if Mode(mode) is Mode.AUTONOMOUS:
            self.human.release(t_s)
        return True

    def step(self, t_s: float, now_ns: int, inbox: Iterable[bytes]) -> StationStep:
        """One period at the station's time ``t_s`` [s] and clock ``now_ns`` [ns]."""
        plant = self.plant
        plant.sense()
        q, dq = plant.q, plant.dq
        tau_h_hat = self.observer.estimate(q, dq, plant.applied)  # of the hand, from the motors' last torque
        while self.pending and self.pending[0].t <= t_s:
            self.request(self.pending.pop(0).mode, t_s)
        step = self.core.step(now_ns=now_ns, inbox=inbox, q=q, dq=dq, comp=self.observer.compensation())
        if step.settled is not None and step.settled.mode is Mode.TELEOP:
            self.human.grasp(t_s, q)
        tau_h = self.human.step(t_s, q, dq)
        plant.push(tau_h)
        plant.apply(step.tau)
        return StationStep(step.outbox, self.core.record(q, dq, tau_h, tau_h_hat, self.human.energy_J))

    def figures(self) -> dict:
        """The master's limits and the human's energy [J], for a summary."""
        return {**self.plant.limit_figures(), "human_energy_J": self.human.energy_J}

