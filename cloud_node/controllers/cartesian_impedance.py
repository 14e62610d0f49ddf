"""Cartesian impedance for a redundant arm: paper eq. 16 plus orientation and a null-space posture.

``tau = Jp^T (K_p (x_ref - x) + K_d (xd_ref - xd))``                    translation (eq. 16)
``    + Jo^T (k_o log(R_ref R^T) - d_o w)``                              orientation
``    + gamma N k_n (q_n - q) - d_n N dq``                               posture in the null space

Each term is passive w.r.t. (-dq, tau) on its own: translation and orientation are springs with the
potentials ``½ x~^T K_p x~`` and ``½ k_o theta²`` (geodesic angle) plus dampers. ``N = I - J^T (J J^T +
λ² I)^-1 J`` is symmetric positive semi-definite, so the null-space damper only dissipates. A projected posture spring is not
the gradient of any potential, so it draws on an energy tank (Ferraguti et al. 2013) that the null-space
damper refills: ``gamma`` in [0, 1] scales the spring so that the tank never goes below zero.
The orientation reference and the posture are the tool orientation and joints at the session start.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from common.linalg import solve as _solve
from common.physics.pinocchio_model import PinocchioModel
from common.control.controller import ControllerPlugin, register
from common.errors import ConfigError
from common.config.fields import doc, positive

_LAMBDA2 = 1e-8  # (damping of the pseudo-inverse)^2: regularises only near singularities


@dataclass(frozen=True)
class CartesianImpedanceConfig:
    """Impedance on the full 6-D task, position and orientation, plus a null-space posture kept passive by
    an energy tank (cloud_node/controllers/cartesian_impedance.py)."""

    kp: tuple[float, ...] = field(default=(500.0,), metadata=doc(
        "N/m", "each > 0, finite; 1 value or 3 (x, y, z)", "Translational stiffness (one value broadcasts)."))
    kd: tuple[float, ...] = field(default=(40.0,), metadata=doc(
        "N·s/m", "each > 0, finite; 1 value or 3 (x, y, z)", "Translational damping (one value broadcasts)."))
    ko: float = field(default=50.0, metadata=doc("N·m/rad", ">= 0, finite", "Isotropic orientation stiffness."))
    do: float = field(default=5.0, metadata=doc("N·m·s/rad", ">= 0, finite", "Isotropic orientation damping."))
    kn: float = field(default=10.0, metadata=doc("N·m/rad", ">= 0, finite", "Null-space posture stiffness."))
    dn: float = field(default=2.0, metadata=doc("N·m·s/rad", ">= 0, finite", "Null-space posture damping."))
    tank_init_J: float = field(default=0.5, metadata=doc(
        "J", ">= 0, finite; <= tank_max_J", "Initial energy of the tank that keeps the posture stiffness passive."))
    tank_max_J: float = field(default=1.0, metadata=doc("J", ">= 0, finite", "Capacity of that energy tank."))

    def __post_init__(self) -> None:
        for key in ("kp", "kd"):
            gains = getattr(self, key)
            if len(gains) not in (1, 3):
                raise ConfigError(f"{key} needs 1 or 3 values, got {len(gains)}")
            for g in gains:
                positive(g, key)
        for key in ("ko", "do", "kn", "dn", "tank_init_J", "tank_max_J"):
            positive(getattr(self, key), key, allow_zero=True)
        if self.tank_init_J > self.tank_max_J:
            raise ConfigError(f"tank_init_J = {self.tank_init_J} exceeds tank_max_J = {self.tank_max_J}")

    def gain(self, key: str) -> np.ndarray:
        """kp [N/m] or kd [N·s/m] over x, y, z, shape (3,)."""
        return np.broadcast_to(np.asarray(getattr(self, key), dtype=float), (3,)).copy()


class CartesianImpedance:
    """kp [N/m], kd [N·s/m]: shape (3,). ko [N·m/rad], do [N·m·s/rad], kn [N·m/rad], dn [N·m·s/rad]: scalars.

    After ``compute``: ``x`` [m], shape (3,); ``damping_power`` [W], the dissipation of the translational
    and rotational dampers (the passivity excess that shortage augmentation may credit, eq. 22);
    ``damping_matrix`` [N·m·s/rad], shape (n, n): ``J^T D_6 J + d_n N``, the torque's linear gain on dq;
    ``tank`` [J] and ``gamma`` [-] of the posture spring; ``target``: (x_ref [m], xd_ref [m/s]) of that compute.
    """

    def __init__(self, model: PinocchioModel, kp: np.ndarray, kd: np.ndarray, *, ko: float, do: float,
                 kn: float, dn: float, tank_init: float, tank_max: float, ts_s: float) -> None:
        self.model = model
        # the 6-D task as one wrench: [force; moment] = k6 * [x~; log(R_ref R^T)] + d6 * ([xd_ref; 0] - J dq)
        self.k6 = np.concatenate([np.asarray(kp, dtype=float).reshape(3), np.full(3, ko)])
        self.d6 = np.concatenate([np.asarray(kd, dtype=float).reshape(3), np.full(3, do)])
        self.kn, self.dn = kn, dn
        self.tank_init, self.tank_max, self.ts = tank_init, tank_max, ts_s
        self.reset()
        self._err = np.zeros(6)
        self._vel_ref = np.zeros(6)
        self._reg = _LAMBDA2 * np.eye(6)
        self._eye = np.eye(model.n)

    def reset(self) -> None:
        """As constructed: a full tank; orientation and posture references taken at the next compute."""
        self.tank = self.tank_init
        self.gamma = 1.0
        self.r_ref: np.ndarray | None = None
        self.q_n: np.ndarray | None = None
        self.x = np.zeros(3)
        self.damping_power = 0.0
        self.target = (np.zeros(3), np.zeros(3))  # the reference of the last compute (x_ref [m], xd_ref [m/s])
        self._jac, self._null = np.zeros((6, self.model.n)), np.zeros((self.model.n, self.model.n))

    @property
    def damping_matrix(self) -> np.ndarray:
        """``J^T D_6 J + d_n N`` at the last ``compute`` [N·m·s/rad], shape (n, n) (on demand)."""
        return self._jac.T @ (self.d6[:, None] * self._jac) + self.dn * self._null

    @classmethod
    def from_config(cls, cfg: CartesianImpedanceConfig, model: PinocchioModel, ts_s: float) -> "CartesianImpedance":
        """The plugin's build: ts_s [s] is the tank's step."""
        return cls(model, cfg.gain("kp"), cfg.gain("kd"), ko=cfg.ko, do=cfg.do, kn=cfg.kn, dn=cfg.dn,
                   tank_init=cfg.tank_init_J, tank_max=cfg.tank_max_J, ts_s=ts_s)

    def compute(self, q: np.ndarray, dq: np.ndarray, x_ref: np.ndarray, xd_ref: np.ndarray) -> np.ndarray:
        """Torque [N·m], shape (n,), at q [rad], dq [rad/s], shape (n,); x_ref [m], xd_ref [m/s], shape (3,)."""
        x, rot, jac = self.model.tool_kinematics(q)
        if self.r_ref is None:
            self.r_ref, self.q_n = rot, q.copy()
        twist = jac @ dq  # [xd; w]
        err, vel_ref = self._err, self._vel_ref
        np.subtract(x_ref, x, out=err[:3])
        err[3:] = pin.log3(self.r_ref @ rot.T)
        vel_ref[:3] = xd_ref
        damp = self.d6 * (vel_ref - twist)
        tau = jac.T @ (self.k6 * err + damp)
        # null space of the 6-D task: N = I - J^T (J J^T + λ² I)^-1 J, symmetric PSD, eigenvalues in (0, 1]
        gram = jac @ jac.T
        gram += self._reg
        null = self._eye - jac.T @ _solve(gram, jac)
        n_dq = null @ dq
        tau_spring = null @ (self.kn * (self.q_n - q))
        # tank: refilled by the null-space damper (power dn dq^T N dq >= 0), drained by the spring's power
        refill = self.dn * float(dq @ n_dq)
        drain = float(dq @ tau_spring)
        budget = self.tank + self.ts * refill
        gamma = 1.0 if self.ts * drain <= budget else max(0.0, budget / (self.ts * drain))
        # (clamped: with gamma = budget / (ts drain) the difference can round to -1e-20)
        self.tank = min(self.tank_max, max(0.0, budget - self.ts * gamma * drain))
        self.gamma = gamma
        self.x = x
        self.target = (x_ref, xd_ref)
        self.damping_power = float(twist @ (self.d6 * twist))
        self._jac, self._null = jac, null
        tau += gamma * tau_spring
        tau -= self.dn * n_dq
        return tau


register(ControllerPlugin("cartesian_impedance", CartesianImpedanceConfig, CartesianImpedance.from_config,
                          provides=("damping_power", "damping_matrix", "target")))
