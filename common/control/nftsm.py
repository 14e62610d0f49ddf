"""The second paper's nonsingular fast terminal sliding-mode (NFTSM) tracker with prescribed-performance torque
tracking, in the reference-velocity form (Slotine–Li) we can defend (docs/SHARED_CONTROL.md, "NFTSM").

Per joint, with the target x* (the proxy in tele-operation, the replay in autonomous mode):

    r = q - x*,   γ₂ = Sat'(ϖ / |r|)                       (42), per joint
    q̇_r = ẋ* - α₁ sig(r)^γ₁ - α₂ sig(r)^γ₂               (clamped to the joints' speed limits)
    s = k (q̇ - q̇_r)                                        (37), with the velocity term's sign of (37)
    q̈_r = ẍ* - (α₁ γ₁ |r|^(γ₁-1) + α₂ γ₂ |r|^(γ₂-1)) ∘ ṙ
    τ = M q̈_r + C q̇_r + D q + E - sat(τ̂_ext) - c₁ sig(s)^δ₁ - c₂ sig(s)^δ₂ - c₃ s + c₄ ϵ  [- ς s + θ̂]

``sig(x)^a = sign(x) |x|^a``; within the boundary layer |s| < φ the terminal term c₂ sig(s)^δ₂ is linear. In
contact, with ``ppc.hybrid``, the law is split along the estimated push's direction ``u = push_hat / |push_hat|``:
along u the position feedback (the terms after the model feedforward) gives way to the lagged goal,
``τ += u uᵀ (goal - feedback)``, and c₄ ϵ corrects it; across u the law tracks the target as above.
The model feedforward ``M q̈_r + C q̇_r + D q + E`` is the rigid-body model's or
the crisp fuzzy model's (common/control/dynamics.py: ``Dynamics.feedforward``); ``sat(τ̂_ext)`` is the
observer's estimate with its cap (its ``comp_limit_nm``); ϵ is the torque-tracking term of the funnel
(common/control/ppc.py) on ``ℇ = push_goal - push_hat``, while the arm touches its environment (its estimated
push above ``ppc.contact_nm``): in free motion the coupling's pull on the arm is what accelerates it, not a
push to render, and a funnel on it is violated by every fast move of the operator's (measured on the FR3: 235
violations in 12 s); ``(c₁, c₂, c₃, c₄)`` are the tele-operation gains
and ``(c₅, c₆, c₇, c₈)`` the autonomous ones. The optional adaptive term is (58) with ``Y = I``, which the paper
leaves unspecified: ``θ̂' = -Λ s - σ θ̂``, a σ-modification towards θ* = 0 at its own rate σ (the paper's Λ
multiplies both terms).

Where this differs from the printed equations, and why:

* the paper feeds the robot's own measured acceleration back ((52), (56)–(57)), which makes the law an
  identity in continuous time and an integrator on s in discrete time; here q̈ appears only through the
  reference's q̈_r, as in Slotine–Li, and the closed loop is ``(M/k) ṡ + (C/k) s = -c₁ sig(s)^δ₁ - … + Δ``;
* (40)–(41) flip the sign of the velocity term; we use (37)'s;
* (43)'s ``e_ref = q_ref - q_s`` makes the autonomous law positive feedback; both modes here use
  ``r = q - x*``, one surface;
* the compensation is capped: against a rigid wall, compensation plus a persistent position error is integral
  action through the observer and winds up to the torque limit;
* the terminal term has a boundary layer: sig(s)^δ₂'s slope is infinite at s = 0, so in discrete time s
  limit-cycles about 0 and the torque chatters (measured on ``planar-teleop``: a total variation in free motion
  215 times computed torque's);
* in contact the position feedback gives way to the asked push along the push (hybrid force/position control,
  the selection from the estimated push): with a target beyond a wall the sliding terms push with the whole
  position error, more than the coupling asks (16 N·m more on ``planar-teleop-wall`` at zero delay), and a funnel
  term that cancels that needs a loop gain through the observer above what keeps it stable (common/control/ppc.py:
  ``max_gain``), so the error either flips the torque every period or sits outside the funnel.

The reaching time to s = 0 and the sliding time to the ϖ-ball are bounded by :meth:`Nftsm.sliding_time_bound_s`
(the paper's (67)–(68), with the factor of Lemma 1 it drops). Inside the ϖ-ball both exponents exceed 1, so
convergence there is asymptotic only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.config.fields import doc, positive
from common.control.dynamics import Dynamics, ModelKeys
from common.control.ppc import Funnel, PpcConfig
from common.control.tracker import Demand, TrackerContext, TrackerPlugin, register
from common.errors import ConfigError

_GAINS = ("alpha1", "alpha2", "c1", "c2", "c3", "c4", "c5", "c6", "c7", "c8")


@dataclass(frozen=True)
class NftsmConfig(ModelKeys):
    """The NFTSM tracker's keys (common/control/nftsm.py); each gain is 1 value or one per joint. ``model``
    picks the feedforward's model."""

    k: float = field(default=1.0, metadata=doc(
        "—", "> 0, finite", "The sliding variable's scale, s = k (q̇ - q̇_r)."))
    alpha1: tuple[float, ...] = field(default=(10.0,), metadata=doc(
        "rad^(1-γ₁)/s", "each > 0, finite", "α₁, the surface's fast term (large errors)."))
    alpha2: tuple[float, ...] = field(default=(10.0,), metadata=doc(
        "rad^(1-γ₂)/s", "each > 0, finite", "α₂, the surface's terminal term (small errors)."))
    gamma1: float = field(default=1.2, metadata=doc("—", "> 1, finite", "γ₁, the fast term's exponent."))
    varpi: float = field(default=0.01, metadata=doc(
        "rad", "> 0, finite", "ϖ: the ball inside which γ₂ exceeds 1 (the finite-time claims end there)."))
    varpi_1: float = field(default=0.4, metadata=doc("—", "0 < ϖ₁ < ϖ₂ < 1", "γ₂'s least value, far out."))
    varpi_2: float = field(default=0.9, metadata=doc("—", "0 < ϖ₁ < ϖ₂ < 1", "γ₂'s largest value outside ϖ."))
    varpi_3: float = field(default=1.1, metadata=doc("—", "1 < ϖ₃ < ϖ₄", "γ₂'s least value inside ϖ."))
    varpi_4: float = field(default=5.0, metadata=doc("—", "1 < ϖ₃ < ϖ₄", "γ₂'s largest value, at the target."))
    delta1: float = field(default=1.8, metadata=doc("—", "> 1, finite", "δ₁, the reaching law's fast exponent."))
    delta2: float = field(default=0.2, metadata=doc("—", "in (0, 1)", "δ₂, the reaching law's terminal exponent."))
    boundary: float = field(default=0.01, metadata=doc(
        "rad/s", ">= 0, finite (0: none)", "φ, the terminal term's boundary layer: within |s| < φ, c₂ sig(s)^δ₂ is "
        "the line c₂ φ^(δ₂-1) s, whose slope is finite (sig(s)^δ₂'s is infinite at 0 and chatters at 1 kHz)."))
    c1: tuple[float, ...] = field(default=(1.0,), metadata=doc(
        "N·m/(rad/s)^δ₁", "each >= 0, finite", "Tele-operation: the reaching law's fast gain."))
    c2: tuple[float, ...] = field(default=(1.0,), metadata=doc(
        "N·m/(rad/s)^δ₂", "each >= 0, finite", "Tele-operation: the reaching law's terminal gain."))
    c3: tuple[float, ...] = field(default=(5.0,), metadata=doc(
        "N·m·s/rad", "each >= 0, finite", "Tele-operation: the linear gain on s."))
    c4: tuple[float, ...] = field(default=(0.5,), metadata=doc(
        "—", "each >= 0, finite", "Tele-operation: the torque-tracking gain on ϵ."))
    c5: tuple[float, ...] = field(default=(1.0,), metadata=doc(
        "N·m/(rad/s)^δ₁", "each >= 0, finite", "Autonomous mode: as c1."))
    c6: tuple[float, ...] = field(default=(1.0,), metadata=doc(
        "N·m/(rad/s)^δ₂", "each >= 0, finite", "Autonomous mode: as c2."))
    c7: tuple[float, ...] = field(default=(5.0,), metadata=doc(
        "N·m·s/rad", "each >= 0, finite", "Autonomous mode: as c3."))
    c8: tuple[float, ...] = field(default=(0.5,), metadata=doc(
        "—", "each >= 0, finite", "Autonomous mode: as c4."))
    compensate: bool = field(default=True, metadata=doc(
        "—", "true, false", "Subtract the observer's capped estimate of the external torque."))
    adaptive: bool = field(default=False, metadata=doc(
        "—", "true, false", "The adaptive term (58) with Y = I: -ς s + θ̂."))
    adapt_rate: float = field(default=1.0, metadata=doc(
        "N·m/rad", "> 0, finite", "Λ in θ̂' = -Λ s - σ θ̂."))
    adapt_leak: float = field(default=1.0, metadata=doc(
        "1/s", ">= 0, finite", "σ: the σ-modification's pull of θ̂ towards 0."))
    adapt_damping: float = field(default=0.01, metadata=doc(
        "N·m·s/rad", ">= 0, finite", "ς: the adaptive term's extra damping on s."))
    ppc: PpcConfig = field(default_factory=PpcConfig, metadata=doc(
        "—", "a table", "Prescribed-performance torque tracking ([teleop.tracker.nftsm.ppc], below)."))

    def __post_init__(self) -> None:
        super().__post_init__()
        for key in ("k", "varpi"):
            positive(getattr(self, key), key)
        for key in _GAINS:
            values, zero_ok = getattr(self, key), key.startswith("c")  # a c may be 0 (its term off), an α not
            if not values or any(not (math.isfinite(v) and (v >= 0.0 if zero_ok else v > 0.0)) for v in values):
                raise ConfigError(f"{key} = {list(values)} must be one or more values {'>= 0' if zero_ok else '> 0'}"
                                  " and finite")
        if not (self.gamma1 > 1.0 and math.isfinite(self.gamma1)):
            raise ConfigError(f"gamma1 = {self.gamma1} must be > 1 and finite")
        if not 0.0 < self.varpi_1 < self.varpi_2 < 1.0 < self.varpi_3 < self.varpi_4 < math.inf:
            raise ConfigError("varpi_1..4 must satisfy 0 < varpi_1 < varpi_2 < 1 < varpi_3 < varpi_4, got "
                              f"{self.varpi_1}, {self.varpi_2}, {self.varpi_3}, {self.varpi_4}")
        if not (self.delta1 > 1.0 and math.isfinite(self.delta1) and 0.0 < self.delta2 < 1.0):
            raise ConfigError(f"delta1 = {self.delta1} must be > 1 and delta2 = {self.delta2} in (0, 1)")
        positive(self.boundary, "boundary", allow_zero=True)
        positive(self.adapt_rate, "adapt_rate")
        positive(self.adapt_leak, "adapt_leak", allow_zero=True)
        positive(self.adapt_damping, "adapt_damping", allow_zero=True)


def sig(x: np.ndarray, a: np.ndarray | float) -> np.ndarray:
    """``sign(x) |x|^a``, elementwise."""
    return np.sign(x) * np.abs(x) ** a


def terminal(s: np.ndarray, a: float, phi: float) -> np.ndarray:
    """``sig(s)^a`` for 0 < a < 1 outside the boundary layer |s| < ``phi``, the line through 0 and its value at
    the layer's edge inside it (``phi`` 0: sig(s)^a everywhere); shape of s."""
    if phi <= 0.0:
        return sig(s, a)
    return np.where(np.abs(s) >= phi, sig(s, a), s * phi ** (a - 1.0))


def gamma2(r: np.ndarray, cfg: NftsmConfig) -> np.ndarray:
    """(42) per joint: ``clip(ϖ/|r|, ϖ₁, ϖ₂)`` outside the ϖ-ball, ``clip(ϖ/|r|, ϖ₃, ϖ₄)`` inside it; shape of r."""
    a = np.abs(r)
    ratio = np.divide(cfg.varpi, a, out=np.full_like(a, np.inf), where=a > 0.0)
    return np.where(a >= cfg.varpi, np.clip(ratio, cfg.varpi_1, cfg.varpi_2), np.clip(ratio, cfg.varpi_3, cfg.varpi_4))


class Nftsm:
    """The tracker (module docstring) on ``dynamics`` for n joints at the period ``ts_s`` [s], with the joints'
    speed limits ``velocity_limits`` [rad/s], shape (n,)."""

    def __init__(self, cfg: NftsmConfig, dynamics: Dynamics, n: int, ts_s: float,
                 velocity_limits: np.ndarray) -> None:
        for key in _GAINS:
            if len(getattr(cfg, key)) not in (1, n):
                raise ConfigError(f"teleop.tracker.{key} needs 1 or {n} values, got {len(getattr(cfg, key))}")
        self.cfg = cfg
        self.dynamics = dynamics
        self.n = n
        self.ts = ts_s
        self.v_max = np.asarray(velocity_limits, dtype=float)
        g = {key: np.broadcast_to(np.asarray(getattr(cfg, key), dtype=float), (n,)).copy() for key in _GAINS}
        self.alpha1, self.alpha2 = g["alpha1"], g["alpha2"]
        self.gains = {False: tuple(g[f"c{i}"] for i in (1, 2, 3, 4)), True: tuple(g[f"c{i}"] for i in (5, 6, 7, 8))}
        self.funnel = Funnel(cfg.ppc, n, ts_s)
        for key, gain in (("c4", self.gains[False][3]), ("c8", self.gains[True][3])):
            least = float(self.funnel.min_gain_cap(gain).max())
            if cfg.ppc.enabled and not cfg.ppc.max_gain > least:
                raise ConfigError(f"ppc.max_gain = {cfg.ppc.max_gain} must exceed {key} (1 + π / (2p)) = {least:g}: "
                                  f"lower {key} or raise max_gain")
        self.reset()

    def reset(self) -> None:
        self.funnel.new_session()
        self.theta = np.zeros(self.n)  # θ̂ [N·m], the adaptive term
        self._dq: np.ndarray | None = None
        self._autonomous: bool | None = None
        self._touching = False
        self._asked = False  # the push asked was a contact's last step
        self.s = np.zeros(self.n)
        self.r = np.zeros(self.n)

    def compute(self, q: np.ndarray, dq: np.ndarray, demand: Demand) -> np.ndarray:
        cfg, d = self.cfg, demand
        ddq = np.zeros(self.n) if self._dq is None else (dq - self._dq) / self.ts
        self._dq = dq.copy()
        r = q - d.q_ref
        g2 = gamma2(r, cfg)
        a = np.abs(r)
        dq_r = d.dq_ref - self.alpha1 * sig(r, cfg.gamma1) - self.alpha2 * sig(r, g2)
        dr = dq - d.dq_ref
        # |r|^(γ₂-1) is bounded by the schedule: γ₂ < 1 only outside ϖ, where it is (ϖ/ϖ₁)^(ϖ₁-1) at most
        slope = self.alpha1 * cfg.gamma1 * a ** (cfg.gamma1 - 1.0) + self.alpha2 * g2 * a ** (g2 - 1.0)
        ddq_r = d.ddq_ref - slope * dr
        over = np.abs(dq_r) > self.v_max  # the reference speed stays within the joints' limits
        if over.any():
            dq_r = np.clip(dq_r, -self.v_max, self.v_max)
            ddq_r = np.where(over, 0.0, ddq_r)
        s = cfg.k * (dq - dq_r)
        self.r, self.s = r, s
        c1, c2, c3, c4 = self.gains[d.autonomous]
        ff = self.dynamics.feedforward(q, dq, ddq, dq_r, ddq_r)
        tau = ff - c1 * sig(s, cfg.delta1) - c2 * terminal(s, cfg.delta2, cfg.boundary) - c3 * s
        if cfg.compensate:
            tau = tau - d.comp
        touching = bool(np.abs(d.push_hat).max() > cfg.ppc.contact_nm)  # NaN (no observer): False
        if cfg.ppc.enabled and np.isfinite(d.push_goal).all():
            goal = self.funnel.goal(d.push_goal)  # lagged as the estimate is, in contact or not
            asked = False
            if touching:
                # the goal asks for a contact when it pushes the way the arm does: a contact pushes one way only,
                # and a goal that pulls the arm off asks for the contact's end, however large it is
                size = np.linalg.norm(d.push_hat)
                asked = bool(d.push_goal @ d.push_hat > cfg.ppc.contact_nm * size)
                err = goal - d.push_hat
                if not self._touching or d.autonomous != self._autonomous or asked != self._asked:
                    self.funnel.reset(err)  # at a contact onset, the arm's or the goal's, its end, and a switch
                if cfg.ppc.hybrid:  # along the push, the asked push in the position feedback's (tau - ff) place
                    u = d.push_hat / size
                    tau = tau + u * (u @ (goal - (tau - ff)))
                tau = tau + c4 * self.funnel.step(err, c4)
            self._asked = asked
        self._touching = touching
        self._autonomous = d.autonomous
        if cfg.adaptive:
            tau = tau - cfg.adapt_damping * s + self.theta
            self.theta = self.theta - self.ts * (cfg.adapt_rate * s + cfg.adapt_leak * self.theta)
        return tau

    def figures(self) -> dict:
        """The funnel's resets and violations (steps it clamped) over the run."""
        return {"funnel_resets": self.funnel.resets, "funnel_violations": self.funnel.violations}

    def sliding_time_bound_s(self, m_max: float) -> float:
        """The bound [s] on the time from any state to the ϖ-ball, with an exact model and no disturbance, for an
        arm whose inertia's largest eigenvalue is ``m_max`` [kg·m²], in tele-operation (docs/SHARED_CONTROL.md):

        * reaching s = 0: with ``V = ½ sᵀ (M/k) s``, ``V' <= -R V^((1+δ₁)/2) - Z V^((1+δ₂)/2)``,
          ``R = min c₁ · n^((1-δ₁)/2) (2k/m_max)^((1+δ₁)/2)`` (the factor of Lemma 1 the paper drops) and
          ``Z = min c₂ (2k/m_max)^((1+δ₂)/2)``; so ``T_r <= 2/(R (δ₁-1)) + 2/(Z (1-δ₂))``, (67);
        * sliding to |r| = ϖ on s = 0: ``ṙ = -α₁ sig(r)^γ₁ - α₂ sig(r)^γ₂`` with γ₂ <= ϖ₂ out there, so
          ``T_s <= 1/(α₁ (γ₁-1)) + 1/(α₂ (1-ϖ₂))``, (68) with its γ̄₂ = ϖ₂.

        Infinite when c₁ or c₂ is 0 on some joint. The speed clamp and the torque limits are outside it."""
        cfg, n = self.cfg, self.n
        c1, c2 = self.gains[False][:2]
        scale = 2.0 * cfg.k / m_max
        big_r = float(c1.min()) * n ** ((1.0 - cfg.delta1) / 2.0) * scale ** ((1.0 + cfg.delta1) / 2.0)
        big_z = float(c2.min()) * scale ** ((1.0 + cfg.delta2) / 2.0)
        if big_r <= 0.0 or big_z <= 0.0:
            return math.inf
        t_r = 2.0 / (big_r * (cfg.delta1 - 1.0)) + 2.0 / (big_z * (1.0 - cfg.delta2))
        t_s = 1.0 / (float(self.alpha1.min()) * (cfg.gamma1 - 1.0)) + 1.0 / (float(self.alpha2.min()) * (1.0 - cfg.varpi_2))
        return t_r + t_s

    @classmethod
    def from_config(cls, cfg: NftsmConfig, context: TrackerContext) -> "Nftsm":
        return cls(cfg, cfg.dynamics(context.arm), context.model.n, context.ts_s, context.velocity_limits)


register(TrackerPlugin("nftsm", NftsmConfig, Nftsm.from_config))
