"""The interval type-2 fuzzy model (common/physics/fuzzy_model.py) identified (tdpa/identify.py) from samples of a
known two-joint arm whose inertia changes with its second joint, as a planar arm's does."""

from __future__ import annotations

import numpy as np
import pytest

from common.errors import ConfigError
from common.control.dynamics import FuzzyDynamics
from common.physics.fuzzy_model import FuzzyModel
from tdpa.identify import Samples, _wls, identify


def _arm_samples(n: int = 4000, seed: int = 0, dry_nm: float = 0.0, swing: float = 1.0) -> Samples:
    """y = M(q_2) q̈ + D q̇ + f sign(q̇), M = [[2 + s cos q_2, 0.5 + 0.5 s cos q_2], [., 0.5]], f = ``dry_nm``,
    s = ``swing``, on a periodic motion of three harmonics of 1.25 Hz (as the excitation presets: the held-out
    last fifth repeats what the model saw)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    phase = rng.uniform(0, 2 * np.pi, (2, 3))
    freq = 1.25 * np.array([[1, 2, 3], [1, 2, 3]])
    q = np.stack([(np.sin(2 * np.pi * freq[j] * t[:, None] + phase[j])).sum(1) * 0.5 for j in range(2)], 1)
    dq = np.gradient(q, t, axis=0)
    ddq = np.gradient(dq, t, axis=0)
    c = swing * np.cos(q[:, 1])
    M = np.stack([np.stack([2 + c, 0.5 + 0.5 * c], 1), np.stack([0.5 + 0.5 * c, np.full(n, 0.5)], 1)], 1)
    y = np.einsum("kij,kj->ki", M, ddq) + 0.3 * dq + dry_nm * np.sign(dq)
    train = np.arange(n) < int(0.8 * n)
    return Samples(np.hstack([ddq, dq, q]), y, train, ["synthetic"], 1e-3)


@pytest.fixture(scope="module")
def identified() -> tuple[FuzzyModel, dict]:
    return identify(_arm_samples(), rules=4, decentralize="full", seed=0)


def test_the_model_beats_one_linear_model_and_its_interval_covers_the_held_out_samples(identified) -> None:
    model, report = identified
    assert model.n_dof == 2 and model.rules == 4 and model.coef.shape == (2, 4, 8)
    assert all(f <= 0.7 * lin for f, lin in zip(report["nrmse"], report["nrmse_linear"])), report
    assert report["interval_coverage"] >= 0.9 and min(report["interval_width_mean_nm"]) > 0
    assert report["gk_objective_monotone"]


def test_each_rule_s_friction_term_takes_the_step_of_dry_friction_that_linear_consequents_miss() -> None:
    """An arm of constant inertia with 5 N·m of dry friction: without the term (ε = 0, the paper's consequents)
    the rules blend over the jump at every reversal; with it the error is a fraction, and the crisp E holds the
    friction."""
    s = _arm_samples(dry_nm=5.0, swing=0.0)
    paper, with_paper = identify(s, rules=4, friction_eps=0.0, ridge=0.0)
    ours, with_ours = identify(s, rules=4, friction_eps=1e-2, ridge=0.0)
    assert np.all(paper.coef[..., -1] == 0.0) and paper.friction_eps == 0.0
    assert all(f < 0.1 * p for f, p in zip(with_ours["nrmse"], with_paper["nrmse"])), (with_ours, with_paper)
    x = s.x[~s.train][7]
    c = ours.crisp(x)
    assert np.allclose(c.M @ x[:2] + c.C @ x[2:4] + c.D @ x[4:] + c.E, ours.predict(x)[0])


def test_the_ridge_shrinks_each_term_by_its_share_of_the_data_whatever_its_units(identified) -> None:
    """The positions in millirad instead of rad: the same model's torques, because the ridge acts on the
    z-scored regressors (an absolute ridge would shrink the term 10⁶ times less)."""
    s = _arm_samples()
    model, _ = identified
    scale = np.array([1.0] * 4 + [1e3] * 2)
    milli, _ = identify(Samples(s.x * scale, s.y, s.train, s.sources, s.ts_s), rules=4, decentralize="full", seed=0)
    held = s.x[~s.train]
    assert np.allclose(milli.predict(held * scale)[0], model.predict(held)[0], rtol=1e-6, atol=1e-9)


def test_the_observer_s_fuzzy_dynamics_keep_the_model_s_torque_where_the_inertia_floor_acts(identified) -> None:
    model, _ = identified

    class HighFloor(FuzzyDynamics):
        SPD_FLOOR = 0.9  # lifts the smaller eigenvalue of this arm's M

    x = _arm_samples(n=200, seed=3).x[50]
    dyn = HighFloor(model)
    M, h, _ = dyn.terms(x[4:], x[2:4], x[:2])
    c = model.crisp(x)
    assert not np.allclose(M, 0.5 * (c.M + c.M.T)) and np.all(np.linalg.eigvalsh(M) > 0)
    assert np.allclose(M @ x[:2] + h, model.predict(x)[0])


def test_the_paper_s_lower_and_upper_fits_differ_only_in_their_intercept() -> None:
    """(7): the weighted fits of y - Δy and y + Δy share every slope, because the regressors hold the constant."""
    s = _arm_samples(n=500)
    xr = np.hstack([np.ones((500, 1)), s.x])
    w = np.random.default_rng(1).random(500)
    lo, up = _wls(xr, s.y[:, 0] - 0.2, w, 0.0), _wls(xr, s.y[:, 0] + 0.2, w, 0.0)
    assert np.allclose(up - lo, [0.4, *[0.0] * 6], atol=1e-8)


def test_the_crisp_matrices_give_the_model_s_own_torque_and_decentralised_ones_are_diagonal(identified) -> None:
    model, _ = identified
    x = _arm_samples(n=200, seed=3).x[50]
    c = model.crisp(x)
    assert np.allclose(c.M @ x[:2] + c.C @ x[2:4] + c.D @ x[4:] + c.E, model.predict(x)[0])
    assert np.all(c.dE > 0) and c.M.shape == (2, 2)
    diag = identify(_arm_samples(n=2000), rules=3, decentralize="diag")[0].crisp(x)
    assert np.count_nonzero(diag.M - np.diag(np.diag(diag.M))) == 0


def test_the_same_seed_writes_the_same_file_and_another_robot_s_model_is_refused(identified, tmp_path) -> None:
    s = _arm_samples(n=2000)
    files = [identify(s, rules=3, seed=4, decentralize="diag")[0].save(tmp_path / f"m{i}.npz").read_bytes() for i in range(2)]
    assert files[0] == files[1]
    model, _ = identified
    back = FuzzyModel.load(model.save(tmp_path / "m.npz"), joints=["joint1", "joint2"])
    assert np.array_equal(back.predict(s.x[:20])[0], model.predict(s.x[:20])[0])
    with pytest.raises(ConfigError, match="is of 2 joints .*this robot has 7") as err:
        FuzzyModel.load(tmp_path / "m.npz", joints=[f"joint{i}" for i in range(1, 8)])
    (tmp_path / "junk.npz").write_bytes(b"not a model")
    with pytest.raises(ConfigError, match="is not a fuzzy model"):
        FuzzyModel.load(tmp_path / "junk.npz")
    assert "\n" not in str(err.value)


def test_too_few_samples_for_the_rules_are_refused_in_one_line() -> None:
    with pytest.raises(ConfigError, match="too few for 9 rules on 2 joints") as err:
        identify(_arm_samples(n=300), rules=9)
    assert "\n" not in str(err.value)
