"""An arm's dynamics for a torque observer: ``M(x) q̈ + h(x) = τ + τ_ext`` (τ without gravity, which the arm
compensates), from the rigid-body model or from the identified fuzzy model (docs/FUZZY.md).

MuJoCo and Pinocchio are imported where they are used: the configuration imports this module, and every
``tdpa`` command loads a configuration (a quarter of a second less at each start).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Protocol

import numpy as np

from common.config.fields import choice, doc, one_of
from common.errors import ConfigError
from common.physics.fuzzy_model import FuzzyModel, coulomb

FRICTION_EPS_RAD_S = 1e-2  # [rad/s] the rigid-body model's Coulomb term: frictionloss · tanh(q̇ / eps)
MODELS: tuple[str, ...] = ("rbd", "fuzzy")


@dataclass(frozen=True)
class ModelKeys:
    """The keys of a plugin that runs on a model of the arm (an observer, a tracker): which one, and the fuzzy
    model's file. A plugin's config inherits them first; its own __post_init__ calls this one's."""

    model: str = field(default="rbd", metadata=doc(
        "—", one_of(MODELS), '"rbd": Pinocchio on the MJCF (its armature, damping and dry friction); "fuzzy": '
        "the identified fuzzy model in fuzzy_model."))
    fuzzy_model: str = field(default="", metadata=doc(
        "—", 'a MODEL.npz of `tdpa identify`; required for model = "fuzzy"', "The fuzzy model (relative to the "
        "config's folder, else the working directory); one of another arm is refused when the scenario loads."))

    def __post_init__(self) -> None:
        choice(self.model, MODELS, "model")
        if self.model == "fuzzy" and not self.fuzzy_model:
            raise ConfigError('model = "fuzzy" needs fuzzy_model: a MODEL.npz of tdpa identify')

    def dynamics(self, arm: "Arm") -> "Dynamics":
        """The dynamics these keys pick, on ``arm`` (its MJCF, and its fuzzy model file as the scenario resolved
        it)."""
        if self.model == "fuzzy":
            if arm.fuzzy is None:
                raise ConfigError('model = "fuzzy" needs its fuzzy_model')
            return FuzzyDynamics(FuzzyModel.load(arm.fuzzy, joints=arm.joints(), arm=arm.digest()))
        return RigidBodyDynamics(arm.mjcf)


@dataclass(frozen=True)
class Arm:
    """An arm an observer runs on: its MJCF (``mjcf``: what Pinocchio and MuJoCo load) and, if identified, its
    fuzzy model file (``fuzzy``)."""

    mjcf: Path
    fuzzy: Path | None = None

    @cached_property
    def _model(self):
        """The MJCF as MuJoCo compiles it, once for every question below."""
        return _mujoco_model(self.mjcf)

    @property
    def n(self) -> int:
        return int(self._model.nv)

    def joints(self) -> list[str]:
        m = self._model
        return [m.joint(i).name for i in range(m.njnt)]

    def digest(self) -> str:
        """A digest of the arm's dynamics (its bodies' masses and inertias, its joints' armature, damping and
        friction): two arms with the same joints but other links differ in it."""
        m = self._model
        parts = [m.body_mass, m.body_inertia, m.dof_armature, m.dof_damping, m.dof_frictionloss]
        return hashlib.sha256(b"".join(np.round(a, 9).astype("<f8").tobytes() for a in parts)).hexdigest()[:16]


class Dynamics(Protocol):
    def terms(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M [N·m·s²/rad], shape (n, n); h [N·m], shape (n,); slack [N·m], shape (n,)) at q [rad], dq [rad/s] and
        ddq [rad/s²], shape (n,) (a model whose M depends only on q ignores ddq). h holds the dry friction at
        its smooth value ``f tanh(q̇ / ε)``; ``slack`` is how far the true friction may lie from it, which is
        Coulomb's set-valued law made continuous: ``f (1 - |tanh(q̇ / ε)|)``, all of ±f at rest, none when
        sliding."""

    def feedforward(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, dq_r: np.ndarray,
                    ddq_r: np.ndarray) -> np.ndarray:
        """A tracker's model torque [N·m], shape (n,), for the reference velocity dq_r [rad/s] and acceleration
        ddq_r [rad/s²] at the arm's q, dq, ddq, shape (n,) each (Slotine–Li): ``M q̈_r + C(q, q̇) q̇_r`` plus the
        joints' damping and dry friction at q̇_r (the reference's sign, which does not chatter at rest)."""


def stick_slack(size: np.ndarray, dq: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """(the dry friction's smooth value ``size · tanh(q̇ / ε)``, its slack ``|size| (1 - |tanh(q̇ / ε)|)``) [N·m],
    shape (n,), for friction of ``size`` [N·m] at dq [rad/s] (Dynamics.terms); zeros for ε = 0."""
    if eps <= 0.0:
        return np.zeros_like(dq), np.zeros_like(dq)
    t = coulomb(dq, eps)
    return size * t, np.abs(size) * (1.0 - np.abs(t))


class RigidBodyDynamics:
    """Pinocchio's M(q) (with the MJCF's armature) and ``h = C(q, q̇) q̇ + D q̇ + f_c tanh(q̇ / eps)``: the
    Coriolis and centrifugal torques, the MJCF's joint damping D and its dry friction (frictionloss) f_c."""

    def __init__(self, mjcf: Path) -> None:
        import pinocchio

        from common.physics.pinocchio_model import PinocchioModel

        arm = _mujoco_model(mjcf)
        if not arm.nsite:
            raise ConfigError(f"'{mjcf}': the observer's rigid-body model needs a site in the MJCF")
        self.rbd = PinocchioModel(mjcf, site=arm.site(0).name)  # its kinematics need a frame; the dynamics do not
        self.friction = arm.dof_frictionloss.copy()
        self._crba = pinocchio.crba
        self._coriolis = pinocchio.computeCoriolisMatrix
        self._zero = np.zeros(self.rbd.n)

    def _mass(self, q: np.ndarray) -> np.ndarray:
        """M(q) [N·m·s²/rad], shape (n, n), whole: crba fills its upper triangle."""
        M = self._crba(self.rbd.model, self.rbd.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def terms(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dry, slack = stick_slack(self.friction, dq, FRICTION_EPS_RAD_S)
        return self._mass(q), self.rbd.inverse_dynamics(q, dq, self._zero) + dry, slack

    def feedforward(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, dq_r: np.ndarray,
                    ddq_r: np.ndarray) -> np.ndarray:
        m = self.rbd.model
        C = self._coriolis(m, self.rbd.data, q, dq)
        dry = stick_slack(self.friction, dq_r, FRICTION_EPS_RAD_S)[0]
        return self._mass(q) @ ddq_r + C @ dq_r + m.damping * dq_r + dry


class FuzzyDynamics:
    """The crisp fuzzy model's M(x) and ``h = C(x) q̇ + D(x) q + E(x)`` at ``x = [q̈, q̇, q]`` (E holds the rules'
    dry friction, whose blended size F gives the slack).

    An inertia matrix is symmetric positive definite; a blend of fitted rule matrices need not be, away from
    the samples it was fitted on, and an observer's ``F = ℴ M⁻¹`` then diverges (measured: a planar run pushed
    off its excitation trajectory; the FR3's fuzzy M at rest at its start pose is singular). So M is symmetrised
    and its eigenvalues kept above ``SPD_FLOOR`` times their mean at the first call.

    That M is not the model's, and the observer's ``ℴ q̇`` term turns ``M q̈`` into ``ℴ q̈`` only for the M its
    gain uses; so what the floor took out, ``(M_model - M) q̈``, goes into h, and ``M q̈ + h`` stays the model's
    own torque (measured on the FR3: the floor alone tripled the estimate's error in free motion). On a
    periodic trajectory ``q̈`` and ``q`` are nearly collinear, so the fit splits their torque between M and D
    freely: the FR3's fuzzy M has a negative eigenvalue all along its excitation run."""

    SPD_FLOOR = 0.1

    def __init__(self, model: FuzzyModel) -> None:
        self.model = model
        self._x = np.zeros(3 * model.n_dof)
        self._floor: float | None = None

    def _crisp(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray):
        """The crisp model (common.physics.fuzzy_model.Crisp) at ``x = [q̈, q̇, q]``."""
        n, x = self.model.n_dof, self._x
        x[:n], x[n:2 * n], x[2 * n:] = ddq, dq, q
        return self.model.crisp(x)

    def terms(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self._crisp(q, dq, ddq)
        w, V = np.linalg.eigh(0.5 * (c.M + c.M.T))
        if self._floor is None:
            self._floor = self.SPD_FLOOR * max(float(w.mean()), np.finfo(float).eps)
        M = (V * np.maximum(w, self._floor)) @ V.T
        h = (c.M - M) @ ddq + c.C @ dq + c.D @ q + c.E
        return M, h, stick_slack(c.F, dq, self.model.friction_eps)[1]

    def feedforward(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, dq_r: np.ndarray,
                    ddq_r: np.ndarray) -> np.ndarray:
        """The crisp model's own M (a feedforward inverts nothing) and C at x, its D q and E, with E's dry
        friction moved to q̇_r."""
        c = self._crisp(q, dq, ddq)
        eps = self.model.friction_eps
        return c.M @ ddq_r + c.C @ dq_r + c.D @ q + c.E + c.F * (coulomb(dq_r, eps) - coulomb(dq, eps))


def _mujoco_model(mjcf: Path):
    """The MJCF as MuJoCo compiles it (mujoco.MjModel)."""
    import mujoco

    return mujoco.MjModel.from_xml_path(str(mjcf))
