"""The MuJoCo plant: model loading, local gravity compensation, torque limits and stepping."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from common.errors import ConfigError


class MujocoPlant:
    """A torque-controlled arm in MuJoCo whose every hinge joint has one ``motor`` actuator.

    Each step is ``sense()`` (kinematics at the current state, then read ``q``, ``dq``, ``tool``)
    followed by ``apply(tau)``, which takes the torque *without gravity* [N·m], shape (n,), adds g(q) as the robot's
    firmware would, clamps to the actuators' ``ctrlrange`` and steps ``timestep`` [s].
    """

    def __init__(self, model_path: str | Path, site: str, *, keyframe: str = "home",
                 q0: tuple[float, ...] = ()) -> None:
        try:
            self.model = mujoco.MjModel.from_xml_path(str(model_path))
        except ValueError as exc:
            raise ConfigError(f"robot.model '{model_path}': MuJoCo cannot load it: {exc}") from None
        m = self.model
        self.n = m.nv
        if m.nq != m.nv or m.nu != m.nv or np.any(m.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
            raise ConfigError(f"robot.model '{model_path}': need hinge joints, each with one motor "
                              f"(nq={m.nq}, nv={m.nv}, nu={m.nu})")
        dof_of_actuator = m.actuator_trnid[:, 0].copy()
        self.site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            names = [m.site(i).name for i in range(m.nsite)]
            raise ConfigError(f"robot.site '{site}' not in the model; sites: {', '.join(names) or 'none'}")
        self.data = mujoco.MjData(m)
        self._gdata = mujoco.MjData(m)  # scratch: gravity from RNE at zero velocity
        self._g = np.zeros(self.n)
        self.ts = float(m.opt.timestep)
        self.tau_limit = np.abs(m.actuator_ctrlrange[np.argsort(dof_of_actuator)]).min(axis=1)
        # ctrl[i] drives dof dof_of_actuator[i]; None where that is the identity (skip a gather)
        self._order = None if np.array_equal(dof_of_actuator, np.arange(self.n)) else dof_of_actuator
        self._limit_min = float(self.tau_limit.min())  # cheap first test in apply()
        self.damping = m.dof_damping.copy()  # viscous D [N·m·s/rad], shape (n,)
        self.saturated_steps = 0  # steps in which any joint hit its torque limit
        self.reset(keyframe=keyframe, q0=q0)

    def reset(self, *, keyframe: str = "home", q0: tuple[float, ...] = ()) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if q0:
            if len(q0) != self.n:
                raise ConfigError(f"robot.q0 has {len(q0)} values, the model has {self.n} joints")
            d.qpos[:] = q0
        else:
            key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, keyframe)
            if key >= 0:
                mujoco.mj_resetDataKeyframe(m, d, key)
        mujoco.mj_forward(m, d)

    def sense(self) -> None:
        """Compute position- and velocity-dependent quantities at the current state (mj_step1)."""
        mujoco.mj_step1(self.model, self.data)

    @property
    def q(self) -> np.ndarray:
        """Joint positions [rad], shape (n,) (a copy)."""
        return self.data.qpos.copy()

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities [rad/s], shape (n,) (a copy)."""
        return self.data.qvel.copy()

    @property
    def tool(self) -> np.ndarray:
        """Tool site position in the world [m], shape (3,) (a copy)."""
        return self.data.site_xpos[self.site_id].copy()

    def gravity(self) -> np.ndarray:
        """g(q) [N·m], shape (n,), at the current position."""
        m, g = self.model, self._gdata
        g.qpos[:] = self.data.qpos
        g.qvel[:] = 0.0
        mujoco.mj_kinematics(m, g)
        mujoco.mj_comPos(m, g)
        mujoco.mj_rne(m, g, 0, self._g)
        return self._g

    def apply(self, tau: np.ndarray) -> None:
        """Command ``tau`` [N·m] (without gravity) plus gravity compensation and integrate (mj_step2)."""
        total = tau + self.gravity()
        limit = self.tau_limit
        if np.abs(total).max() > self._limit_min and (np.abs(total) > limit).any():
            self.saturated_steps += 1
            total = np.minimum(np.maximum(total, -limit), limit)
        self.data.ctrl[:] = total if self._order is None else total[self._order]
        mujoco.mj_step2(self.model, self.data)
