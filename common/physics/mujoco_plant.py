"""The MuJoCo plant: model loading, local gravity compensation, torque limits and stepping."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from common.errors import ConfigError

# [N·m] a torque on a limit up to rounding (as torque_bounds() gives it) does not count as the limit biting
LIMIT_TOL_NM = 1e-9
_NORM_MARGIN = 1.0 - 1e-12
_CONTACT_ROWS = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS)  # constraint types from here on are contacts


class MujocoPlant:
    """A torque-controlled arm in MuJoCo whose every hinge joint has one ``motor`` actuator.

    Each step is ``sense()`` (kinematics at the current state, then read ``q``, ``dq``, ``tool``)
    followed by ``apply(tau)``, which takes the torque *without gravity* [N·m], shape (n,), limits its
    rate to ``rate_limit`` [N·m/s] (0 = none) as libfranka does, adds g(q) as the robot's firmware
    would, clamps the total to the actuators' ``ctrlrange`` and steps ``timestep`` [s]. Each limit
    counts the steps in which it bit; ``velocity_limits`` [rad/s], shape (n,), are only counted.
    """

    def __init__(self, model_path: str | Path, site: str, *, keyframe: str = "home",
                 q0: tuple[float, ...] = (), rate_limit: float = 0.0,
                 velocity_limits: tuple[float, ...] = (), keyframe_key: str = "robot.keyframe") -> None:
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
        self._torque2_below_all = float(self.tau_limit.min()) ** 2 * _NORM_MARGIN
        self.damping = m.dof_damping.copy()  # viscous D [N·m·s/rad], shape (n,)
        if velocity_limits and len(velocity_limits) != self.n:
            raise ConfigError(f"robot.velocity_limits_rad_s has {len(velocity_limits)} values, "
                              f"the model has {self.n} joints")
        self.velocity_limits = np.asarray(velocity_limits, dtype=float) if velocity_limits else None
        # [(rad/s)^2] a squared norm below which no joint reaches its velocity limit (the margin covers the dot
        # product's rounding): a cheap first test in sense(), as _torque2_below_all [(N·m)^2] is in apply()
        self._speed2_below_all = float(self.velocity_limits.min()) ** 2 * _NORM_MARGIN if velocity_limits else 0.0
        self.max_delta = rate_limit * self.ts  # [N·m] per step; 0 = no rate limit
        self.tip_geoms = {i for i in range(m.ngeom) if m.geom_bodyid[i] == m.site_bodyid[self.site_id]
                          and m.geom_contype[i] | m.geom_conaffinity[i]}
        self._wrench = np.zeros(6)
        self.saturated_steps = 0  # steps in which any joint hit its torque limit
        self.rate_limited_steps = 0  # steps in which the torque-rate limit bit
        self.velocity_limited_steps = 0  # steps in which any joint exceeded its velocity limit
        # [J] cumulative ts*(-dq)·(applied - commanded): what the rate and torque limits changed in the
        # energy at the robot's port (its observer books the torque the core commands), and its lowest value
        self.limiter_energy = 0.0
        self.limiter_energy_min = 0.0
        self.keyframe_key = keyframe_key  # the config key that names the keyframe, for its error
        self.reset(keyframe=keyframe, q0=q0)

    @classmethod
    def from_scenario(cls, scenario) -> "MujocoPlant":
        """The plant of a :class:`common.config.scenario.Scenario` (MuJoCo loads ``robot.scene``)."""
        r = scenario.robot
        return cls(scenario.scene_path(), r.site, keyframe=r.keyframe, q0=r.q0, rate_limit=r.rate_limit_nm_s,
                   velocity_limits=r.velocity_limits_rad_s)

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
            elif m.nkey:  # a model without keyframes starts at zeros; one with them must name one it has
                names = ", ".join(m.key(i).name for i in range(m.nkey))
                raise ConfigError(f"{self.keyframe_key} = '{keyframe}' is not a keyframe of the model; its keyframes: "
                                  f"{names}")
        mujoco.mj_forward(m, d)
        self._last_tau = np.zeros(self.n)  # the rate limiter starts from rest
        self._g_step = self.gravity().copy()
        self.applied = np.zeros(self.n)  # the torque the last step applied, without gravity [N·m]
        self._contact: np.ndarray | None = None  # contact_torque() of the last step, once asked for

    def brake(self) -> None:
        """The arm held by its brakes, as when the robot's control process dies: at rest where it is,
        the rate limiter's memory cleared (a new process starts from zero torque)."""
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._last_tau = np.zeros(self.n)
        self._contact = None

    def sense(self) -> None:
        """Compute position- and velocity-dependent quantities at the current state (mj_step1),
        and g(q) for this step's compensation and bounds."""
        mujoco.mj_step1(self.model, self.data)
        self._g_step = self.gravity()  # its buffer: rewritten only at the next sense (at this q until then)
        if self.velocity_limits is not None:
            dq = self.data.qvel
            # below the least limit in norm (one call) is below every limit; else the joints are compared
            if dq.dot(dq) > self._speed2_below_all and (np.abs(dq) > self.velocity_limits).any():
                self.velocity_limited_steps += 1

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
        g.qpos[:] = self.data.qpos  # its velocities stay zero: mj_rne reads the cvel that no mj_comVel set
        mujoco.mj_kinematics(m, g)
        mujoco.mj_comPos(m, g)
        mujoco.mj_rne(m, g, 0, self._g)
        return self._g

    def joint_inertia(self) -> np.ndarray:
        """The diagonal of the mass matrix at the current position, armature included [kg·m²], shape (n,)."""
        full = np.zeros((self.n, self.n))
        mujoco.mj_fullM(self.model, self.data, full)
        return np.diag(full).copy()

    def torque_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The torques without gravity [N·m] the actuators can apply at this step (after ``sense()``):
        (lo, hi), shape (n,) each, the torque limits less g(q). :meth:`apply` passes a torque in
        this box unchanged but for the rate limit, which acts after the PC as libfranka's does (its
        effect on the energy is ``limiter_energy``)."""
        return -self.tau_limit - self._g_step, self.tau_limit - self._g_step

    def command_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The torques without gravity [N·m] the motors will actually apply this step (after ``sense()``): (lo, hi),
        shape (n,) each. :meth:`apply` turns any command into its clip to this box: the rate limit's window
        around the last step's torque, within :meth:`torque_bounds` (a window beyond them collapses onto the
        nearer bound, as the rate limit then the torque limit do in turn)."""
        lo, hi = self.torque_bounds()
        if not self.max_delta:
            return lo, hi
        last, delta = self._last_tau, self.max_delta
        return np.minimum(np.maximum(last - delta, lo), hi), np.minimum(np.maximum(last + delta, lo), hi)

    def bounds(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """The box a channel scheme's robot side asks for (``RobotSide.bounds``): ``torque``, the torque limits
        (:meth:`torque_bounds`), or ``command``, what the motors will apply (:meth:`command_box`)."""
        return self.command_box() if kind == "command" else self.torque_bounds()

    def apply(self, tau: np.ndarray) -> None:
        """Command ``tau`` [N·m] (without gravity) plus gravity compensation and integrate (mj_step2)."""
        commanded = tau
        if self.max_delta:
            last = self._last_tau
            if np.abs(tau - last).max() > self.max_delta:
                self.rate_limited_steps += 1
                tau = np.minimum(np.maximum(tau, last - self.max_delta), last + self.max_delta)
            self._last_tau = tau
        total = tau + self._g_step
        limit = self.tau_limit
        if total.dot(total) > self._torque2_below_all and (np.abs(total) > limit + LIMIT_TOL_NM).any():
            self.saturated_steps += 1
            total = np.minimum(np.maximum(total, -limit), limit)
            tau = total - self._g_step
        self.applied = tau
        if tau is not commanded:
            # the energy the limits kept in the channel (> 0) or released beyond the command (< 0)
            self.limiter_energy -= self.ts * self.data.qvel.dot(tau - commanded)
            self.limiter_energy_min = min(self.limiter_energy_min, self.limiter_energy)
        self.data.ctrl[:] = total if self._order is None else total[self._order]
        mujoco.mj_step2(self.model, self.data)
        self._contact = None

    def limit_figures(self) -> dict[str, float]:
        """The summary figures of the limits: steps in which each bit, and the limiter energy [J]."""
        return {"torque_saturated_steps": self.saturated_steps, "torque_rate_limited_steps": self.rate_limited_steps,
                "velocity_limited_steps": self.velocity_limited_steps, "limiter_energy_J": self.limiter_energy,
                "limiter_energy_min_J": self.limiter_energy_min}

    def push(self, tau_ext: np.ndarray) -> None:
        """Apply the external joint torque ``tau_ext`` [N·m], shape (n,), from the next step on, until
        changed: a hand on a master device (MuJoCo's ``qfrc_applied``)."""
        self.data.qfrc_applied[:] = tau_ext

    def contact_torque(self) -> np.ndarray:
        """The external joint torque the environment applied to the arm through its contacts in the last
        step [N·m], shape (n,): ``J_cᵀ f_c`` over the constraint rows of contact type only, because
        ``qfrc_constraint`` also holds the joints' dry friction (frictionloss) and their limits. Computed once a
        step, however often asked (the slave core and the log both want it); not to be written to."""
        if self._contact is None:
            m, d = self.model, self.data
            self._contact = np.zeros(self.n)
            if d.ncon:  # without contacts there are no contact rows (the common case in free motion)
                contact = d.efc_type >= _CONTACT_ROWS
                if contact.any():
                    mujoco.mj_mulJacTVec(m, d, self._contact, np.where(contact, d.efc_force, 0.0))
        return self._contact

    def interaction_torque(self) -> np.ndarray:
        """The joint torque the arm applies to its environment through its contacts in the last step
        [N·m], shape (n,): ``-J_cᵀ f_c`` (:meth:`contact_torque`, reversed)."""
        return -self.contact_torque()

    def contact_force(self) -> float:
        """Normal force [N] on the tool body's colliding geoms in the last step (after ``apply``)."""
        m, d = self.model, self.data
        total = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 in self.tip_geoms or c.geom2 in self.tip_geoms:
                mujoco.mj_contactForce(m, d, i, self._wrench)
                total += self._wrench[0]
        return total
