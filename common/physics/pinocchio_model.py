"""The robot's model on Pinocchio, built from the same MJCF that MuJoCo loads: the cloud controller's kinematics,
the slave tracker's inverse dynamics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from common.errors import ConfigError


class PinocchioModel:
    """Forward kinematics and the tool Jacobian of ``site`` (a frame of the MJCF model), and the inverse dynamics."""

    def __init__(self, model_path: str | Path, site: str) -> None:
        try:
            self.model = pin.buildModelFromMJCF(str(model_path))
        except Exception as exc:  # pinocchio raises its own C++ exception types
            raise ConfigError(f"robot.model '{model_path}': Pinocchio cannot load it: {exc}") from None
        if self.model.nq != self.model.nv:
            raise ConfigError(f"robot.model '{model_path}': nq={self.model.nq} != nv={self.model.nv}")
        if not self.model.existFrame(site):
            names = [f.name for f in self.model.frames]
            raise ConfigError(f"robot.site '{site}' is not a Pinocchio frame; frames: {', '.join(names)}")
        self.n = self.model.nq
        self.frame_id = self.model.getFrameId(site)
        self.data = self.model.createData()

    def tool_kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At joints q [rad], shape (n,): the tool position [m], shape (3,), its orientation, shape (3, 3),
        and its world-aligned Jacobian, shape (6, n): linear rows [m/rad] first, angular [1/1] after."""
        m, d = self.model, self.data
        jac = pin.computeFrameJacobian(m, d, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED)  # runs the FK too
        pose = pin.updateFramePlacement(m, d, self.frame_id)
        return pose.translation.copy(), pose.rotation.copy(), jac

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """The joint torque without gravity [N·m], shape (n,), that gives the acceleration ddq [rad/s²] at
        q [rad] and dq [rad/s], shape (n,) each: ``M(q) ddq + C(q, dq) dq + D dq``, with the model's armature
        in M and its viscous joint damping D (both read from the MJCF). Gravity is left out because the
        plant compensates it, as the FR3's firmware does."""
        m, d = self.model, self.data
        return pin.rnea(m, d, q, dq, ddq) - pin.computeGeneralizedGravity(m, d, q) + m.damping * dq
