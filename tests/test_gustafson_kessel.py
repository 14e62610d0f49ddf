"""Gustafson–Kessel clustering (tdpa/gustafson_kessel.py) on samples whose clusters are known."""

from __future__ import annotations

import numpy as np
import pytest

from common.errors import ConfigError
from tdpa.gustafson_kessel import gustafson_kessel


def _three_lines(seed: int = 0, per: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """Three elongated clusters (the shape of locally linear data) around known centres."""
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0], [6.0, 1.0], [2.0, 7.0]])
    directions = np.array([[1.0, 0.2], [0.1, 1.0], [1.0, -1.0]])
    parts = [c + rng.normal(0, 1.5, (per, 1)) * d / np.linalg.norm(d) + rng.normal(0, 0.1, (per, 2))
             for c, d in zip(centres, directions)]
    return np.vstack(parts), centres


def test_it_finds_elongated_clusters_and_their_orientation() -> None:
    X, centres = _three_lines()
    res = gustafson_kessel(X, 3, seed=1)
    assert res.converged
    found = res.centers[np.argsort(res.centers[:, 0] + 10 * res.centers[:, 1])]
    want = centres[np.argsort(centres[:, 0] + 10 * centres[:, 1])]
    assert np.abs(found - want).max() < 0.3
    # each covariance's main axis is its cluster's direction
    for v, F in zip(res.centers, res.covariances):
        axis = np.linalg.eigh(F)[1][:, -1]
        i = int(np.argmin(np.linalg.norm(centres - v, axis=1)))
        d = np.array([[1.0, 0.2], [0.1, 1.0], [1.0, -1.0]])[i]
        assert abs(axis @ d) / np.linalg.norm(d) > 0.99
    assert np.allclose(res.memberships.sum(axis=0), 1.0)


def test_the_objective_never_increases_and_a_seed_gives_the_same_result() -> None:
    X, _ = _three_lines(seed=3)
    a = gustafson_kessel(X, 3, seed=7)
    b = gustafson_kessel(X, 3, seed=7)
    assert np.all(np.diff(a.objective) <= 1e-9 * np.abs(a.objective[:-1]))
    assert np.array_equal(a.memberships, b.memberships) and a.objective == b.objective
    assert not np.array_equal(gustafson_kessel(X, 3, seed=8).memberships, a.memberships)


def test_regularisation_keeps_a_flat_cluster_invertible() -> None:
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.normal(size=400), np.zeros(400), rng.normal(size=400)])  # no spread in y at all
    res = gustafson_kessel(X, 2, seed=0, gamma=0.01)
    assert np.all(np.isfinite(res.centers)) and np.all(np.linalg.eigvalsh(res.covariances) > 0)


@pytest.mark.parametrize("args, said", [
    ((np.zeros((5, 2)), 3), "too few"), ((np.zeros((100, 2)), 1), "at least 2 clusters"),
    ((np.full((100, 2), np.nan), 2), "not finite"), ((np.zeros(100), 2), "shape (N, d)")])
def test_bad_input_fails_in_one_line(args, said: str) -> None:
    with pytest.raises(ConfigError, match=said.replace("(", r"\(").replace(")", r"\)")) as err:
        gustafson_kessel(*args)
    assert "\n" not in str(err.value)
