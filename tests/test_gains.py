"""``tdpa gains`` (tdpa/gains.py): the LMI (76) on the NFTSM's tele-operation gains, per rule of a fuzzy model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tdpa.cli import main
from tdpa.gains import FLOOR, PairGains, joint_index, rule_indices
from tdpa.identify import identify
from test_fuzzy_model import _arm_samples


def _gains(c3: float, c4: float, c1: float = 1.0, c2: float = 1.0, t: float = 0.02) -> PairGains:
    return PairGains(*(np.array([c]) for c in (c1, c2, c3, c4)), 1.0, t)


def test_upsilon_exceeds_root_two_whatever_the_gains_and_nears_it_with_strong_damping_and_a_weak_torque_gain() -> None:
    m = np.array([0.5, 0.5])
    near = joint_index(m, _gains(1e3, 0.01), _gains(1e3, 0.01), 0)
    far = joint_index(m, _gains(1.0, 5.0), _gains(1.0, 5.0), 0)
    assert near is not None and far is not None
    assert FLOOR < near < FLOOR * 1.001
    assert far > 1.5 * FLOOR
    rng = np.random.default_rng(0)
    for _ in range(5):
        g = [_gains(*rng.uniform(0.1, 20.0, 2)) for _ in range(2)]
        value = joint_index(m, *g, 0)
        assert value is not None and value > FLOOR


def test_with_diagonal_p_and_m_the_rules_inertia_drops_out_of_76() -> None:
    """(76) sees M only through P M⁻¹, so any positive inertia gives the same least Υ."""
    g = (_gains(5.0, 0.5), _gains(3.0, 1.0))
    values = [joint_index(np.array(m), *g, 0) for m in ([0.1, 0.5], [2.0, 0.05], [1.0, 1.0])]
    assert max(values) - min(values) < 1e-4 * values[0]


def test_a_rule_whose_inertia_is_not_positive_is_reported_and_not_solved() -> None:
    model, _ = identify(_arm_samples(n=2000), rules=3, decentralize="full", seed=0)
    assert (model.rule_inertias() > 0).all()
    coef = model.coef.copy()
    coef[1, 2, 1 + 1] = -0.1  # joint 2's q̈ coefficient in rule 3
    bad = dataclasses.replace(model, coef=coef)
    assert bad.rule_inertias()[2, 1] == pytest.approx(-0.1)
    g = _gains(5.0, 0.5)
    g2 = PairGains(*(np.repeat(getattr(g, k), 2) for k in ("c1", "c2", "c3", "c4")), 1.0, 0.02)
    rules = rule_indices(bad, model, g2, g2)
    assert [r.bad_joints for r in rules] == [[], [], [1]]
    assert rules[2].upsilon is None and rules[2].joints[1] is None and rules[2].joints[0] is not None
    assert rules[0].upsilon == pytest.approx(rules[1].upsilon) and rules[0].upsilon > FLOOR


def test_the_command_reports_each_rule_and_refuses_a_scenario_without_tele_operation(runner, tmp_path) -> None:
    model, _ = identify(_arm_samples(n=2000), rules=3, decentralize="full", seed=0)
    path = model.save(tmp_path / "m.npz")
    result = runner.invoke(main, ["gains", str(path), "--scenario", "planar-teleop"])
    assert result.exit_code == 0, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 + 3 + 1 and lines[-1].startswith("Υ = ")
    assert float(lines[-1].split()[2].rstrip(",")) > math.sqrt(2.0)
    for args, why in ((["--scenario", "planar-fig5"], "not a tele-operation scenario"),
                      (["--scenario", "fr3-teleop"], "this robot has 7"),
                      (["--scenario", "planar-teleop", "--set", "teleop.tracker.nftsm.c4=[1.0, 2.0, 3.0]"],
                       "teleop.tracker.nftsm.c4 needs 1 value or one per joint")):
        bad = runner.invoke(main, ["gains", str(path), *args])
        assert bad.exit_code == 2 and why in bad.output
        assert len(bad.output.strip().splitlines()) == 1
