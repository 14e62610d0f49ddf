"""Channel passivation schemes as plugins: each scheme gives a robot side and a cloud side.

A core holds its side behind the small interface below and never asks which scheme it holds, as
aioquic's connection holds its congestion control. A scheme is one module that calls
:func:`register`; ``tdpa.scheme`` names it.

* :class:`RobotSide` (robot_node/core.py, in the ``active`` state): ``receive`` the command's vector
  and the peer's cumulative input energy; ``step`` gives the torque to apply and the vector the state
  packet carries; ``idle`` gives that vector outside ``active``.
* :class:`CloudSide` (cloud_node/core.py): ``flow`` gives the virtual robot's velocity of this step
  from the received state; ``command`` gives, once the controller ran, the vector the command packet
  carries. ``requires`` names the controller attributes it reads, checked when the core is built.

Both hold ``port``, their passivity observer/controller, whose energies and figures the logs and the
summaries read, and restart its accounting in ``new_session``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

if TYPE_CHECKING:  # only for the annotations: common.config imports this package
    from common.config import TdpaSection


class Port(Protocol):
    """What the cores, logs and summaries read of a side's PO/PC (energies [J]; common.node_report)."""

    e_in: float
    e_out: float
    e_diss: float
    e_cut: float
    shortage: float
    w: float
    coef: float
    coef_max: float
    w_min: float
    w_min_acting: float
    gated_deficit_max: float
    limited_deficit_max: float
    active_steps: int
    gated_steps: int
    limited_steps: int

    @property
    def energy(self) -> float: ...


class RobotSide(Protocol):
    port: Port
    tau_d: np.ndarray  # the command before the PC [N·m], shape (n,)

    def receive(self, value: np.ndarray, e_in: float) -> None:
        """The newest command's vector, shape (n,), and the cloud's cumulative input energy [J]."""

    def step(self, dq: np.ndarray, tau_bounds: tuple[np.ndarray, np.ndarray] | None
             ) -> tuple[np.ndarray, np.ndarray]:
        """(the torque to apply without gravity [N·m], the state packet's vector), shapes (n,)."""

    def idle(self, dq: np.ndarray) -> np.ndarray:
        """The state packet's vector outside ``active`` (the robot applies only local damping)."""

    def new_session(self) -> None: ...


class CloudSide(Protocol):
    port: Port
    requires: tuple[str, ...]  # controller attributes this side reads

    def flow(self, dq_rd: np.ndarray, q_rd: np.ndarray, q_c: np.ndarray, tau_c: np.ndarray) -> np.ndarray:
        """The virtual robot's velocity dq_c [rad/s], shape (n,), from the newest state (dq_rd: its
        vector, q_rd [rad]), the virtual robot's q_c [rad] and the previous torque tau_c [N·m]."""

    def command(self, dq_c: np.ndarray, tau_c: np.ndarray, controller) -> np.ndarray:
        """The command packet's vector, shape (n,), once the controller gave ``tau_c`` [N·m]."""

    def new_session(self) -> None: ...


@dataclass(frozen=True)
class Scheme:
    """One scheme: its two sides' factories, the drift method its cloud side corrects with, and the
    parameters both sides must share (in every frame's digest, common/shared_config.py)."""

    name: str
    robot: Callable[["TdpaSection", int, float, np.ndarray], RobotSide]  # (tdpa, n, ts_s, damping D)
    cloud: Callable[["TdpaSection", int, float, object], CloudSide]  # (tdpa, n, ts_s, drift)
    drift_method: Callable[["TdpaSection"], str]
    shared: Callable[["TdpaSection", int], dict] = lambda tdpa, n: {}  # (tdpa, n) -> JSON-able


SCHEMES: dict[str, Scheme] = {}


def register(scheme: Scheme) -> Scheme:
    SCHEMES[scheme.name] = scheme
    return scheme


from common.channel import energy, wave  # noqa: E402,F401  (the bundled schemes register themselves)
