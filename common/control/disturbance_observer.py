"""The fuzzy-model-based torque observer of the second paper, in the consistent form (docs/FUZZY.md): a
nonlinear disturbance observer after Chen et al., on ``M q̈ + h = τ + τ_ext`` (common/control/dynamics.py).

    τ̂ = Z + ℴ q̇,   Ż = -F Z + F (h - τ - ℴ q̇),   F = ℴ M⁻¹,

so that ``dτ̂/dt = F (τ_ext - τ̂)``: a first-order estimate with time constant ``M/ℴ`` per joint, which
needs no acceleration. The paper prints ``τ* = Z - B`` with the opposite sign of ``h``; as printed the
estimate converges to ``-τ_ext - 2ℴq̇``. The gain ``ℴ`` [N·m·s/rad], shape (n, n), is the paper's scalar made a
constant matrix, set at the first step from M there, ``ℴ = M(x_0) / time_constant_s``: then ``F = I / time_constant_s``
at the start pose, every joint's estimate first-order with that time constant and none coupled to another's
(a diagonal ℴ leaves M's coupling in F: on the planar arm a joint's 63 % rise took 2.6 time constants). Z is
integrated by implicit Euler, ``(I + ts F) Z' = Z + ts F w``, stable for any period.

Dry friction. Sliding, it is ``f sign(q̇)``, which h holds (smoothed); sticking, Coulomb's law says only that
it lies within ±f, and the torque a held joint's motors exert then tells a push from friction only beyond
that bound. So h's friction may move within its slack (common/control/dynamics.py): each step takes the value
that leaves the implied external torque ``M q̈ + h - τ`` nearest the estimate, so the estimate does not
drift, while the joint sticks, towards the share of a push that friction took (docs/FUZZY.md: 11 % of a 5 N·m
step on the FR3 without it). Taking f = 0 at rest instead is what a smooth friction model does.

The fuzzy model's memberships are over ``x = [q̈, q̇, q]``; its q̈ is the backward difference of q̇, which the
friction's choice uses too (the observer's law itself needs none). The paper's ``+ s`` coupling to the
controller's sliding variable belongs to the next issue's controller and is left out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.config.fields import doc, positive
from common.control.dynamics import Arm, Dynamics, ModelKeys
from common.control.observer import ObserverPlugin, register
from common.linalg import inv, solve


@dataclass(frozen=True)
class DisturbanceObserverConfig(ModelKeys):
    """The torque observer on the rigid-body or the fuzzy model (common/control/disturbance_observer.py)."""

    time_constant_s: float = field(default=0.02, metadata=doc(
        "s", "> 0, finite", "The estimate's time constant M/ℴ at the start pose."))
    comp_limit_nm: float = field(default=5.0, metadata=doc(
        "N·m", ">= 0, finite", "The cap on the estimate a controller compensates (a wall plus a persistent "
        "position error would otherwise wind it up to the torque limit)."))

    def __post_init__(self) -> None:
        super().__post_init__()
        positive(self.time_constant_s, "time_constant_s")
        positive(self.comp_limit_nm, "comp_limit_nm", allow_zero=True)


class DisturbanceObserver:
    """The observer (module docstring) on ``dynamics`` of n joints at the period ``ts_s`` [s], with the time
    constant ``time_constant_s`` [s] and the compensation cap ``comp_limit_nm`` [N·m]."""

    def __init__(self, dynamics: Dynamics, n: int, ts_s: float, time_constant_s: float, comp_limit_nm: float) -> None:
        self.dynamics = dynamics
        self.n = n
        self.ts = ts_s
        self.time_constant_s = time_constant_s
        self.comp_limit = comp_limit_nm
        self._eye = np.eye(n)
        self.reset()

    def reset(self) -> None:
        self.gain: np.ndarray | None = None  # ℴ [N·m·s/rad], shape (n, n), from the first step's M
        self.z = np.zeros(self.n)
        self._dq = None
        self.tau_hat = np.zeros(self.n)

    def time_constants_s(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The estimate's time constants at q, dq (at rest: q̈ = 0): ``1 / eig(ℴ M⁻¹)`` [s], shape (n,), ascending."""
        M = self.dynamics.terms(q, dq, np.zeros(self.n))[0]
        return np.sort(1.0 / np.linalg.eigvals(self.gain @ np.linalg.inv(M)).real)

    def estimate(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        ddq = np.zeros(self.n) if self._dq is None else (dq - self._dq) / self.ts
        self._dq = dq.copy()
        M, h, slack = self.dynamics.terms(q, dq, ddq)
        if self.gain is None:  # the first state: the estimate starts at zero from here
            self.gain = M / self.time_constant_s
            self.z = -self.gain @ dq
            return self.tau_hat
        F = self.gain @ inv(M)
        # sticking, the dry friction is any torque within its slack: the one that leaves the estimate nearest
        # the torque the step implies (module docstring)
        h = h + np.clip(self.tau_hat - (M @ ddq + h - tau), -slack, slack)
        w = h - tau - self.gain @ dq
        self.z = solve(self._eye + self.ts * F, self.z + self.ts * (F @ w))
        self.tau_hat = self.z + self.gain @ dq
        return self.tau_hat

    def compensation(self) -> np.ndarray:
        return np.clip(self.tau_hat, -self.comp_limit, self.comp_limit)

    @classmethod
    def from_config(cls, cfg: DisturbanceObserverConfig, arm: Arm, ts_s: float) -> "DisturbanceObserver":
        return cls(cfg.dynamics(arm), arm.n, ts_s, cfg.time_constant_s, cfg.comp_limit_nm)


register(ObserverPlugin("disturbance", DisturbanceObserverConfig, DisturbanceObserver.from_config))
