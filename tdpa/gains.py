"""``tdpa gains``: the second paper's H∞ condition, the LMI (76), on our NFTSM gains, per rule of a fuzzy model
(docs/SHARED_CONTROL.md, "The H∞ index").

In tele-operation the master's and the slave's sliding variables obey, per robot and with our s = k (q̇ - q̇_r),

    (M/k) ṡ = -A₁ sig(s)^δ₁ - A₂ sig(s)^δ₂ - A₃ s + A₄ ϵ + Δτ                                       (72)

with ``A_i = diag(c_i)`` and the observer's error dynamics ``F = I / T``. The index bounds the output
``℮ = X₁ s + X₂ ϵ``, the two robots' sliding mismatch and torque mismatch, by ``∫℮ᵀ℮ < Υ² ∫ϵᵀϵ``. (76) asks for a
diagonal P > 0 with Ξ < 0, and Υ² is minimised over P. Three readings of ours:

* the multipliers 𝒩 of (75) are taken as 0. They enter Ξ only through its Δτ row and Ξ₅₅. A negative definite
  Ξ₅₅ can only tighten the other blocks through its couplings (their Schur complement subtracts a positive
  semidefinite term), and with 𝒩 = 0, Ξ₅₅ = -2 P M⁻¹ F < 0 for any P > 0. So 𝒩 = 0 gives the least Υ;
* with P, M and every A diagonal, Ξ splits into one LMI per joint, coupling that joint's master and slave. Υ is
  the largest of the joints' least values;
* a rule is the fuzzy model's rule l, with M its diagonal ``M^l_aa`` (common/physics/fuzzy_model.py:
  ``FuzzyModel.rule_inertias``). A rule whose inertia is not positive on some joint has no (76): it is reported,
  not solved.

Whatever the gains, Υ > √2: (76) < 0 implies its principal block on ϵ and ℮, ``[[-Υ² I, X₂ᵀ], [X₂, -I]] < 0``,
that is Υ² > σ_max(X₂)² = 2. cvxpy (the ``[gains]`` extra) solves each LMI with Clarabel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.config.fields import per_joint
from common.config.load import load_scenario
from common.control.nftsm import NftsmConfig
from common.errors import ConfigError, EnvironmentFailure
from common.physics.fuzzy_model import FuzzyModel
from tdpa.baselines import baseline

X1 = np.array([[1.0, -1.0], [0.0, 0.0]])
X2 = np.array([[0.0, 0.0], [1.0, -1.0]])
FLOOR = math.sqrt(2.0)
_MARGIN = 1e-7  # Ξ <= -margin I and P >= margin I: the LMI's strict inequalities, as a solver can hold them


@dataclass(frozen=True)
class PairGains:
    """One robot's tele-operation gains for (72): ``c1``…``c4`` [—, per joint], shape (n,) each, its sliding
    variable's scale ``k`` and its observer's time constant ``time_constant_s`` [s]."""

    c1: np.ndarray
    c2: np.ndarray
    c3: np.ndarray
    c4: np.ndarray
    k: float
    time_constant_s: float

    @classmethod
    def of(cls, cfg: NftsmConfig, n: int, time_constant_s: float, prefix: str) -> "PairGains":
        """The gains of ``cfg`` (the table ``prefix``) for ``n`` joints; a ConfigError for a length that is not 1
        or ``n``."""
        return cls(*(per_joint(getattr(cfg, key), f"{prefix}.{key}", n) for key in ("c1", "c2", "c3", "c4")),
                   cfg.k, time_constant_s)


def joint_index(m: np.ndarray, master: PairGains, slave: PairGains, joint: int) -> float | None:
    """The least Υ of (76) for ``joint``, with ``m`` = (the master's, the slave's) inertia [kg·m²] there, shape
    (2,); None when no P satisfies it."""
    try:
        import cvxpy as cp
    except ImportError:
        raise EnvironmentFailure("tdpa gains needs cvxpy: pip install 'tdpa-cloud[gains]'") from None
    pair = (master, slave)
    minv = np.array([g.k / mi for g, mi in zip(pair, m)])  # (M/k)⁻¹
    a = {i: np.array([getattr(g, f"c{i}")[joint] for g in pair]) for i in (1, 2, 3, 4)}
    f = np.array([1.0 / g.time_constant_s for g in pair])
    p = cp.Variable(2)
    ups2 = cp.Variable()

    def pma(v: np.ndarray):
        """P M⁻¹ diag(v), a 2 × 2 diagonal expression."""
        return cp.diag(cp.multiply(p, minv * v))

    z, eye = np.zeros((2, 2)), np.eye(2)
    xi = cp.bmat([
        [-2 * pma(a[3]), z, z, pma(a[4]), z, X1.T],
        [z, -2 * pma(a[1]), z, z, z, z],
        [z, z, -2 * pma(a[2]), z, z, z],
        [pma(a[4]), z, z, -ups2 * eye, z, X2.T],
        [z, z, z, z, -2 * pma(f), z],
        [X1, z, z, X2, z, -eye],
    ])
    sym = 0.5 * (xi + xi.T)  # Ξ is symmetric by construction; cvxpy wants to see it
    problem = cp.Problem(cp.Minimize(ups2), [sym << -_MARGIN * np.eye(12), p >= _MARGIN])
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.SolverError:
        return None
    if problem.status not in ("optimal", "optimal_inaccurate") or ups2.value is None:
        return None
    return math.sqrt(float(ups2.value))


@dataclass(frozen=True)
class RuleIndex:
    """One rule's result: ``upsilon`` (the largest joint's least Υ, None if some joint is infeasible), per joint
    ``joints`` (None where infeasible or not solved), and ``bad_joints``, where the rule's inertia is not positive."""

    rule: int
    upsilon: float | None
    joints: list[float | None]
    bad_joints: list[int]


def rule_indices(slave_model: FuzzyModel, master_model: FuzzyModel, master: PairGains,
                 slave: PairGains) -> list[RuleIndex]:
    """(76) per rule of the two models, rule l of the master's with rule l of the slave's (they need as many)."""
    ms, mm = slave_model.rule_inertias(), master_model.rule_inertias()
    if ms.shape != mm.shape:
        raise ConfigError(f"the master's model has {mm.shape[0]} rules of {mm.shape[1]} joints and the slave's "
                          f"{ms.shape[0]} of {ms.shape[1]}: (76) pairs rule l of one with rule l of the other")
    out = []
    for rule in range(ms.shape[0]):
        m = np.stack([mm[rule], ms[rule]])  # (2, n)
        bad = [j for j in range(m.shape[1]) if not (m[:, j] > 0.0).all()]
        joints = [None if j in bad else joint_index(m[:, j], master, slave, j) for j in range(m.shape[1])]
        ok = not bad and all(v is not None for v in joints)
        out.append(RuleIndex(rule, max(joints) if ok else None, joints, bad))  # type: ignore[type-var]
    return out


def gains_report(model: Path, scenario: str, master_model: Path | None, overrides: list[str]) -> dict:
    """The H∞ index of ``scenario``'s tele-operation gains as the ``nftsm`` baseline runs it (tdpa/baselines.py;
    [teleop.tracker.nftsm] for the slave,
    [teleop.master_nftsm] for the master, a disturbance observer on each) on each rule of ``model`` (the slave's) and ``master_model`` (the
    master's; default: ``model``, as for a master whose twin has the slave's inertia)."""
    # (76) has an observer on each robot: the master's too
    base = [*baseline("nftsm").overrides, "teleop.master_observer.name='disturbance'"]
    sc = load_scenario(scenario, overrides=[*base, *overrides])
    if not sc.teleop.enabled:
        raise ConfigError(f"'{scenario}' is not a tele-operation scenario: (76) joins a master and a slave")
    arm, master_arm = sc.tracker_arm(), sc.tracker_arm(master=True)
    slave_model = FuzzyModel.load(model, joints=arm.joints(), arm=arm.digest())  # this slave's, not another arm's
    master_fuzzy = (FuzzyModel.load(master_model, joints=master_arm.joints(), arm=master_arm.digest())
                    if master_model else slave_model)
    n = slave_model.n_dof

    def time_constant(section) -> float:
        t = getattr(section.params, "time_constant_s", None)
        if t is None:
            raise ConfigError(f"observer '{section.name}' has no time constant: (76) needs the disturbance "
                              "observer's F = I / T")
        return float(t)

    slave = PairGains.of(sc.teleop.tracker.params, n, time_constant(sc.observer), "teleop.tracker.nftsm")
    master = PairGains.of(sc.teleop.master_nftsm, n, time_constant(sc.teleop.master_observer), "teleop.master_nftsm")
    rules = rule_indices(slave_model, master_fuzzy, master, slave)
    solved = [r.upsilon for r in rules if r.upsilon is not None]
    return {"model": str(model), "master_model": str(master_model or model), "scenario": scenario,
            "floor": FLOOR, "upsilon": max(solved) if len(solved) == len(rules) else None,
            "rules": [{"rule": r.rule, "upsilon": r.upsilon, "joints": r.joints, "bad_joints": r.bad_joints}
                      for r in rules]}


def gains_lines(report: dict) -> str:
    """The report as the lines ``tdpa gains`` prints."""
    def num(v: float | None) -> str:
        return "infeasible" if v is None else f"{v:.4f}"

    lines = [f"{report['scenario']} on {report['model']} (master: {report['master_model']}); Υ > √2 = "
             f"{report['floor']:.4f} whatever the gains"]
    for r in report["rules"]:
        bad = f"; inertia not positive on joint(s) {', '.join(str(j + 1) for j in r['bad_joints'])}" \
            if r["bad_joints"] else ""
        lines.append(f"  rule {r['rule'] + 1}: Υ {num(r['upsilon'])}  (per joint: "
                     f"{', '.join('—' if v is None else f'{v:.3f}' for v in r['joints'])}){bad}")
    worst = report["upsilon"]
    lines.append(f"Υ = {num(worst)}" + ("" if worst is None else f", {worst / report['floor']:.3f} × the floor")
                 + ("" if worst is not None else ": some rule has no P > 0 with Ξ < 0"))
    return "\n".join(lines)
