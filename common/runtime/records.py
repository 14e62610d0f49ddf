"""What a node did in one control cycle, as typed records whose field names are the run log's.

The recorder (common/runtime/recorder.py) writes a record by field name, and the record types are the log's
schema: :data:`FIELDS` is built from them. Which record a field belongs to says which node owns it,
which is how a real run's two logs are merged (tdpa/merge.py):

* the robot node logs :class:`PlantRecord` (the arm, as its shell sensed and drove it) and
  :class:`RobotRecord` (its core: the command and the robot port);
* the cloud node logs :class:`CloudRecord` (its core: the virtual robot, the controller, the cloud port);
* every node logs the clock fields ``t`` [s] (the node's time: since its start, or the session's
  start on the cloud) and ``t_clock`` [s] (the host's monotonic clock; = t in lockstep);
* ``E_obs`` [J], the observed channel energy (eq. 9), needs both ports: lockstep logs it, and the
  merge of a real run's logs computes it.

The tele-operation topology (docs/SHARED_CONTROL.md) has a log of its own (:data:`TELEOP_FIELDS`): the
slave station logs :class:`PlantRecord` and :class:`SlaveRecord`, the operator station :class:`MasterRecord`.

A record refers to its node's arrays without copying them: write it in the cycle it was made.
"""

from __future__ import annotations

import typing
from typing import Annotated, NamedTuple

import numpy as np

Joints = Annotated[np.ndarray, "n"]  # one value per joint, shape (n,)
Point = Annotated[np.ndarray, 3]  # a world-frame position, shape (3,)


class PlantRecord(NamedTuple):
    """The arm in a cycle, from the robot node's shell."""

    q_r: Joints  # robot joints [rad]
    dq_r: Joints  # [rad/s]
    tau_r: Joints  # the torque commanded to the plant, without gravity [N·m]
    x_r: Point  # the tool at q_r [m]
    f_contact: float  # normal contact force on the tool after the step [N]
    tau_applied: Joints  # the torque applied, after the rate limit and the clamp, without gravity [N·m]
    tau_ext_true: Joints  # the environment's torque on the arm through its contacts, J_cᵀ f_c [N·m]
    tau_ext_hat: Joints  # the torque observer's estimate of the external torque at q_r [N·m]; NaN without one

    @classmethod
    def of(cls, plant, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, x: np.ndarray,
           tau_ext_hat: np.ndarray) -> "PlantRecord":
        """After ``plant.apply(tau)`` (common.physics.mujoco_plant.MujocoPlant): the state q, dq and tool x
        sensed before it, what the step applied and met, and the observer's estimate at q, dq."""
        return cls(q, dq, tau, x, plant.contact_force(), plant.applied, plant.contact_torque(), tau_ext_hat)


class RobotRecord(NamedTuple):
    """The robot core in a cycle: the command it held and its port (``alpha``: the PC's coefficient)."""

    tau_d: Joints  # the command as received (hold-last), before the PC [N·m]
    alpha: float
    E1_in: float  # robot port energies [J]
    E1_out: float
    E1_diss: float
    S1: float  # its shortage credit [J]
    W1: float  # its balance [J]

    @classmethod
    def of(cls, tau_d: np.ndarray, port) -> "RobotRecord":
        """From the command and a port (common.channel.Port)."""
        return cls(tau_d, port.coef, port.e_in, port.e_out, port.e_diss, port.shortage, port.w)


class CloudRecord(NamedTuple):
    """The cloud core in a cycle: the virtual robot, the controller and its port (``beta``: the PC's coefficient)."""

    q_c: Joints  # the virtual robot [rad]
    dq_c: Joints  # [rad/s]
    q_rd: Joints  # the robot's position as last received [rad]
    tau_c: Joints  # the controller's torque of this cycle [N·m]
    x_ref: Point  # the reference [m]
    x_c: Point  # the virtual robot's tool [m]; NaN before the session
    drift: float  # |q_c - q_rd| [rad]
    beta: float
    E2_in: float  # cloud port energies [J]
    E2_out: float
    E2_diss: float
    S2: float
    W2: float


class SlaveRecord(NamedTuple):
    """The slave station's core in a cycle (tele-operation): the proxy, the tracker's target, the mode
    and the slave's wave port (``alpha_s``: its PC's coefficient). The arm itself is a PlantRecord."""

    p: Joints  # the proxy [rad]
    dp: Joints  # [rad/s]
    q_ref: Joints  # the tracker's target [rad]: the proxy, or the replay; NaN while the joints are damped
    q_mr: Joints  # the master's position as last received [rad]
    tau_int: Joints  # the interaction torque the arm applies to its environment [N·m]
    tau_goal: Joints  # the push the tracker is asked for [N·m]: the coupling's pull, or the recording's; NaN if none
    mode_s: float  # the slave's mode: 0 teleop, 1 autonomous
    replay: float  # the replay's state (common.wire.codec.REPLAY_STATES)
    w_s: float  # the slave's position-channel weight [0, 1]
    alpha_s: float
    Es_in: float  # slave port energies [J]
    Es_out: float
    Es_diss: float
    Ws: float


class ExciteRecord(NamedTuple):
    """The excitation core in a cycle (an identification run, robot_node/excitation.py): its joint target
    and the known external torque the run pushes the arm with (none, or a step or a sine: a human's on a
    master device, a test torque for an observer)."""

    q_target: Joints  # the joint PD's target [rad]
    dq_target: Joints  # [rad/s]
    tau_push: Joints  # the known external torque on the arm (MuJoCo's qfrc_applied) [N·m]


class MasterRecord(NamedTuple):
    """The operator station in a cycle: the master device, the human's hand, the mode and the master's
    wave port (``alpha_m``: its PC's coefficient)."""

    q_m: Joints  # master joints [rad]
    dq_m: Joints  # [rad/s]
    tau_m: Joints  # the port's torque on the master, without gravity [N·m]
    tau_h: Joints  # the human's torque [N·m]
    tau_h_hat: Joints  # the master's torque observer's estimate of it [N·m]; NaN without one
    E_h: float  # the energy the human put into the master [J], cumulative
    q_sr: Joints  # the slave's position as last received [rad]
    mode_m: float  # the mode the slave last acknowledged: 0 teleop, 1 autonomous
    w_m: float  # the master's position-channel weight [0, 1]
    alpha_m: float
    Em_in: float  # master port energies [J]
    Em_out: float
    Em_diss: float
    Wm: float


CLOCK: tuple[str, ...] = ("t", "t_clock")
RECORDS: tuple[type, ...] = (PlantRecord, RobotRecord, CloudRecord)
TELEOP_RECORDS: tuple[type, ...] = (PlantRecord, SlaveRecord, MasterRecord)
EXCITE_RECORDS: tuple[type, ...] = (PlantRecord, ExciteRecord)
ROBOT_FIELDS: tuple[str, ...] = CLOCK + PlantRecord._fields + RobotRecord._fields  # what the robot node logs
CLOUD_FIELDS: tuple[str, ...] = CLOCK + CloudRecord._fields  # what the cloud node logs


def _shape(tp) -> tuple[int | str, ...]:
    return (typing.get_args(tp)[1],) if typing.get_origin(tp) is Annotated else ()


def _fields(records: tuple[type, ...]) -> dict[str, tuple[int | str, ...]]:
    return {
        **{name: () for name in CLOCK},
        **{name: _shape(tp) for rec in records for name, tp in typing.get_type_hints(rec, include_extras=True).items()},
        "E_obs": (),
    }


# field -> per-cycle shape ("n" = joints), in the log's order: the cloud topology's log, the tele-operation
# topology's (its E_obs: both wave ports' energies) and an excitation run's (no channel: its E_obs is NaN)
FIELDS: dict[str, tuple[int | str, ...]] = _fields(RECORDS)
TELEOP_FIELDS: dict[str, tuple[int | str, ...]] = _fields(TELEOP_RECORDS)
EXCITE_FIELDS: dict[str, tuple[int | str, ...]] = _fields(EXCITE_RECORDS)
SCHEMAS: dict[str, dict[str, tuple[int | str, ...]]] = {"cloud": FIELDS, "teleop": TELEOP_FIELDS,
                                                       "excite": EXCITE_FIELDS}
TELEOP_MARKER = MasterRecord._fields[0]  # a field only the tele-operation schema has: a log with it is one
EXCITE_MARKER = ExciteRecord._fields[0]  # likewise for an excitation run's
# fields that logs written before them lack (the loader fills them with NaN): the plant's applied and contact
# torques and the observers' estimates
LATER_FIELDS: tuple[str, ...] = ("tau_applied", "tau_ext_true", "tau_ext_hat", "tau_h_hat")
