"""Prescribed-performance torque tracking, the second paper's (47)–(51) (docs/SHARED_CONTROL.md): a funnel
``ϰ(t)`` that the torque-tracking error ``ℇ`` must stay inside, and the tangent transform that turns ℇ into
the NFTSM law's torque-tracking term ``ϵ`` (common/control/nftsm.py), which grows without bound as ℇ nears
the funnel's wall.

    ϰ(t) = (ϰ0 - ϰ∞) e^(-ı t) + ϰ∞,    ϵ = ℇ + ϰ∞ tan(π ξ / (2 p)),   ξ = ℇ / ϰ(t),

per joint, with t the time since the funnel's last reset. Three choices of ours, each where the paper is
silent or ill-posed:

* the paper adds the dimensionless ``R(ξ) = tan(π ξ / (2p))`` to a torque; we scale it by ϰ∞, so that ϵ is a
  torque [N·m] whatever the units, and its gain on small errors still grows as the funnel narrows;
* in discrete time ℇ can leave the funnel within a step (contact onset, a sharp delay), where the tangent
  would flip sign; ``|ξ / p|`` is clamped to ``clamp`` and each step it acts on is counted as a violation;
* the tangent's slope is capped, as the NFTSM's terminal term has a boundary layer: the estimate ℇ is compared
  with moves by only ``ts / (T + ts)`` of a torque change per period (the observer's time constant T, in rigid
  contact), so a loop gain ``c dϵ/dℇ`` above ``(T + ts) / ts`` (21 at T = 20 ms) flips the torque every period,
  and the tangent's slope grows without bound towards the funnel's wall. Beyond the ``|ξ|`` at which
  ``c dϵ/dℇ`` reaches ``max_gain``, R continues as its tangent line there. Measured on ``planar-teleop-wall``
  at zero delay before the cap: the torque-tracking term swung between -1 and -16 N·m every period, the contact
  force between 60 and 3 N, in 39 tele-operated contact episodes, with 1 780 violations;
* the funnel acts in contact only, and is reset (t = 0, ``ϰ0`` at least ``|ℇ| / (p · reset_margin)``) at each
  contact event and at each mode switch in contact, which the caller signals (common/control/nftsm.py): the
  arm's contact onset (a funnel that had narrowed in free motion would otherwise be violated by the first
  contact), and the goal's own contact starting or ending while the arm touches: its component along the arm's
  push crossing ``contact_nm`` (a replayed lift-off with the arm still on the surface asks for a push of 0 at
  once; under a sharp delay a burst of waves can swing the coupling's pull to draw the arm off the surface, a
  contact's end however large the pull). The paper's asymmetric bound ``h`` of (47) cannot be
  expressed with its symmetric (50), so we leave it out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.config.fields import doc, positive
from common.errors import ConfigError


@dataclass(frozen=True)
class PpcConfig:
    """Prescribed-performance torque tracking (common/control/ppc.py)."""

    enabled: bool = field(default=True, metadata=doc(
        "—", "true, false", "Torque tracking: without it the law tracks positions only (the paper's [16]-like "
        "baseline)."))
    kappa0_nm: float = field(default=20.0, metadata=doc(
        "N·m", "> kappa_inf_nm, finite", "ϰ0: the funnel's half-width at a reset (raised to the error there when "
        "that is larger)."))
    kappa_inf_nm: float = field(default=1.0, metadata=doc(
        "N·m", "> 0, finite", "ϰ∞: the funnel's final half-width."))
    rate_1_s: float = field(default=2.0, metadata=doc(
        "1/s", "> 0, finite", "ı: how fast the funnel narrows."))
    p: float = field(default=1.0, metadata=doc(
        "—", "> 0, finite", "The tangent's range: R(ξ) = tan(π ξ / (2p)) on |ξ| < p."))
    clamp: float = field(default=0.98, metadata=doc(
        "—", "in (0, 1)", "The largest |ξ / p| the tangent is evaluated at; a step clamped is a violation."))
    reset_margin: float = field(default=0.5, metadata=doc(
        "—", "in (0, 1)", "At a reset ϰ0 is at least |ℇ| / (p · reset_margin): the error starts inside."))
    goal_filter_s: float = field(default=0.02, metadata=doc(
        "s", ">= 0, finite", "The goal's first-order lag: the observer's time constant, so that the goal and the "
        "estimate it is compared with see a torque alike (0: none)."))
    max_gain: float = field(default=15.0, metadata=doc(
        "—", "> c · (1 + π / (2p)) for each torque-tracking gain c, finite", "The largest loop gain c dϵ/dℇ: the "
        "tangent continues as a line beyond it. Below (T + ts) / ts of the observer (21 at T = 20 ms), else the "
        "torque flips every period in rigid contact."))
    hybrid: bool = field(default=True, metadata=doc(
        "—", "true, false", "In contact, along the estimated push's direction the position feedback gives way to "
        "the asked push (lagged), which the funnel's term corrects; across it the law tracks the target. false: "
        "the paper's form, the funnel's term added to the whole law (docs/SHARED_CONTROL.md)."))
    contact_nm: float = field(default=0.5, metadata=doc(
        "N·m", "> 0, finite", "Contact: the estimated push's largest joint above this. The funnel acts only then, "
        "and is reset at its onset, and when the push asked along the arm's push crosses this too."))

    def __post_init__(self) -> None:
        for key in ("kappa0_nm", "kappa_inf_nm", "rate_1_s", "p", "max_gain", "contact_nm"):
            positive(getattr(self, key), key)
        if not self.kappa0_nm > self.kappa_inf_nm:
            raise ConfigError(f"kappa0_nm = {self.kappa0_nm} must exceed kappa_inf_nm = {self.kappa_inf_nm}")
        positive(self.goal_filter_s, "goal_filter_s", allow_zero=True)
        for key in ("clamp", "reset_margin"):
            if not 0.0 < getattr(self, key) < 1.0:
                raise ConfigError(f"{key} = {getattr(self, key)} must lie in (0, 1)")


class Funnel:
    """The funnel and the transform of n joints' torque-tracking error (module docstring), stepped at ``ts_s``
    [s]. ``violations``: the steps at which the clamp acted (any joint)."""

    def __init__(self, cfg: PpcConfig, n: int, ts_s: float) -> None:
        self.cfg = cfg
        self.n = n
        self.ts = ts_s
        self.violations = 0
        self.resets = 0
        self._t = 0.0
        self._kappa0 = np.full(n, cfg.kappa0_nm)
        self._goal: np.ndarray | None = None
        self._pull = ts_s / (cfg.goal_filter_s + ts_s)  # the lag's implicit-Euler weight
        self._edges: dict[bytes, float] = {}  # _least_edge per gain set

    def new_session(self) -> None:
        """Forget the goal's lag (a new session's goal starts where asked); the counts run on over the run."""
        self._goal = None

    def goal(self, raw: np.ndarray) -> np.ndarray:
        """The goal [N·m], shape (n,), through the first-order lag ``goal_filter_s`` (it starts at ``raw``)."""
        self._goal = raw.copy() if self._goal is None else self._goal + self._pull * (raw - self._goal)
        return self._goal

    def kappa(self) -> np.ndarray:
        """ϰ(t) [N·m], shape (n,), now."""
        c = self.cfg
        return (self._kappa0 - c.kappa_inf_nm) * math.exp(-c.rate_1_s * self._t) + c.kappa_inf_nm

    def reset(self, err: np.ndarray) -> None:
        """Start the funnel again (t = 0) around the error ``err`` [N·m], shape (n,)."""
        c = self.cfg
        self._t = 0.0
        self._kappa0 = np.maximum(c.kappa0_nm, np.abs(err) / (c.p * c.reset_margin))
        self.resets += 1

    def min_gain_cap(self, gain: np.ndarray) -> np.ndarray:
        """The least ``max_gain`` the torque-tracking gains ``gain`` [—], shape (n,), allow: their loop gain at
        ξ = 0 once the funnel has narrowed, ``c (1 + π / (2p))``."""
        return gain * (1.0 + 0.5 * math.pi / self.cfg.p)

    def step(self, err: np.ndarray, gain: np.ndarray) -> np.ndarray:
        """ϵ [N·m], shape (n,), of the error ``err`` [N·m], shape (n,), this step, for the torque-tracking gains
        ``gain`` [—], shape (n,), that multiply it; then time moves on a step."""
        c = self.cfg
        kappa = self.kappa()
        u = err / kappa / c.p  # ξ / p
        a = np.abs(u)
        worst = a.max()
        if worst > c.clamp:
            self.violations += 1
        if worst <= self._least_edge(gain):  # the cap cannot bind (the usual case): the tangent alone
            r = np.tan(0.5 * math.pi * u)
        else:
            edge = self._edge(gain, kappa)
            line = np.tan(0.5 * math.pi * edge) + 0.5 * math.pi / np.cos(0.5 * math.pi * edge) ** 2 * (a - edge)
            r = np.where(a <= edge, np.tan(0.5 * math.pi * u), np.sign(u) * line)
        self._t += self.ts
        return err + c.kappa_inf_nm * r

    def _edge(self, gain: np.ndarray, kappa: np.ndarray | float) -> np.ndarray:
        """Per joint, the |ξ / p| at which c dϵ/dℇ = 1 + (ϰ∞ / (ϰ p)) (π/2) sec²(π ξ / (2p)) reaches max_gain,
        at most the clamp, for the gains ``gain`` and the funnel's half-width ``kappa`` [N·m]."""
        c = self.cfg
        ratio = np.divide(c.max_gain, gain, out=np.full(self.n, np.inf), where=gain > 0.0)  # a gain of 0: no cap
        sec2 = (ratio - 1.0) * (2.0 * c.p * kappa) / (math.pi * c.kappa_inf_nm)
        return np.minimum(c.clamp, np.arccos(1.0 / np.sqrt(np.maximum(sec2, 1.0))) / (0.5 * math.pi))

    def _least_edge(self, gain: np.ndarray) -> float:
        """The least edge over every joint and width (the funnel at its narrowest, ϰ∞), once per gain set."""
        key = gain.tobytes()
        if key not in self._edges:
            self._edges[key] = float(self._edge(gain, self.cfg.kappa_inf_nm).min())
        return self._edges[key]
