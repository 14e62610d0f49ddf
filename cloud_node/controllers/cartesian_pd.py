"""Cartesian PD controller, paper eq. 16: ``tau_c = J^T (K_p (x_ref - x) + K_d (xd_ref - J dq))``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.physics.pinocchio_model import PinocchioModel
from common.control.controller import ControllerPlugin, register
from common.errors import ConfigError
from common.config.fields import doc, positive

AXES = "xyz"


@dataclass(frozen=True)
class CartesianPDConfig:
    """A PD on the tool position over the task axes, paper eq. 16 (cloud_node/controllers/cartesian_pd.py)."""

    axes: str = field(default="xyz", metadata=doc(
        "—", 'distinct letters of "xyz"', 'Task axes of the tool position, e.g. "xyz" or "xz".'))
    kp: tuple[float, ...] = field(default=(500.0,), metadata=doc(
        "N/m", "each > 0, finite; 1 value or one per axis", "Stiffness per task axis (one value broadcasts)."))
    kd: tuple[float, ...] = field(default=(40.0,), metadata=doc(
        "N·s/m", "each > 0, finite; 1 value or one per axis", "Damping per task axis (one value broadcasts)."))

    def __post_init__(self) -> None:
        if not self.axes or any(a not in AXES for a in self.axes) or len(set(self.axes)) != len(self.axes):
            raise ConfigError(f"axes = '{self.axes}' must be distinct letters from 'xyz'")
        for key in ("kp", "kd"):
            gains = getattr(self, key)
            if len(gains) not in (1, len(self.axes)):
                raise ConfigError(f"{key} needs 1 or {len(self.axes)} values, got {len(gains)}")
            for g in gains:
                positive(g, key)

    def gain(self, key: str) -> np.ndarray:
        """kp [N/m] or kd [N·s/m] as a vector over the task axes, shape (len(axes),)."""
        return np.broadcast_to(np.asarray(getattr(self, key), dtype=float), (len(self.axes),)).copy()


class CartesianPD:
    """PD on the tool position over the task ``axes`` (e.g. "xz" for a planar arm).

    kp [N/m], kd [N·s/m]: shape (len(axes),); axes off the task get no stiffness and no damping. After ``compute``: ``x`` is the tool position [m],
    shape (3,), and ``damping_power`` [W] is ``xd^T K_d xd`` with ``xd = J dq``, the controller's
    own dissipation (its passivity excess, eq. 22); ``damping_matrix`` [N·m·s/rad], shape (n, n), is
    ``J^T K_d J``, the torque's linear gain on dq (the wave scheme solves its port with it).
    """

    def __init__(self, model: PinocchioModel, axes: str, kp: np.ndarray, kd: np.ndarray) -> None:
        self.model = model
        # gains over all three axes, zero off the task: no row selection in the loop
        rows = [AXES.index(a) for a in axes]
        self.kp = np.zeros(3)
        self.kd = np.zeros(3)
        self.kp[rows] = np.asarray(kp, dtype=float).reshape(len(axes))
        self.kd[rows] = np.asarray(kd, dtype=float).reshape(len(axes))
        self.reset()

    def reset(self) -> None:
        """As constructed (the PD law keeps no state besides its last outputs)."""
        self.x = np.zeros(3)
        self.damping_power = 0.0
        self.target = (np.zeros(3), np.zeros(3))  # the reference of the last compute (x_ref [m], xd_ref [m/s])
        self._j = np.zeros((3, self.model.n))

    @property
    def damping_matrix(self) -> np.ndarray:
        """``J^T K_d J`` at the last ``compute`` [N·m·s/rad], shape (n, n) (computed on demand: only
        the wave scheme asks)."""
        return self._j.T @ (self.kd[:, None] * self._j)

    @classmethod
    def from_config(cls, cfg: CartesianPDConfig, model: PinocchioModel, ts_s: float) -> "CartesianPD":
        """The plugin's build: ts_s [s] is not needed by a PD law."""
        return cls(model, cfg.axes, cfg.gain("kp"), cfg.gain("kd"))

    def compute(self, q: np.ndarray, dq: np.ndarray, x_ref: np.ndarray, xd_ref: np.ndarray) -> np.ndarray:
        """Torque [N·m], shape (n,), at joints q [rad], dq [rad/s]; x_ref [m], xd_ref [m/s], shape (3,)."""
        x, _, jac = self.model.tool_kinematics(q)
        j = jac[:3]
        xd = j @ dq
        self.x = x
        self.target = (x_ref, xd_ref)
        self.damping_power = float(xd @ (self.kd * xd))
        self._j = j
        return j.T @ (self.kp * (x_ref - x) + self.kd * (xd_ref - xd))


register(ControllerPlugin("cartesian_pd", CartesianPDConfig, CartesianPD.from_config,
                          provides=("damping_power", "damping_matrix", "target")))
