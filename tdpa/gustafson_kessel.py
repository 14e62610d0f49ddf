"""Gustafson–Kessel fuzzy clustering (issue 15's identification, begun): fuzzy c-means with an adaptive
Mahalanobis norm per cluster, so that clusters take the elongated shapes of locally linear dynamics.

Per iteration, with memberships ``U`` (c, N) whose columns sum to 1 and the fuzziness ``m`` > 1:

* centres ``v_i = Σ_k u_ik^m x_k / Σ_k u_ik^m``;
* fuzzy covariances ``F_i = Σ_k u_ik^m (x_k - v_i)(x_k - v_i)ᵀ / Σ_k u_ik^m``, regularised as Babuška,
  van der Veen and Kaymak propose (optionally blended with ``gamma`` times the identity scaled to the whole
  data's covariance volume, then their eigenvalues kept above ``1/beta`` of the largest), so that a flat
  cluster keeps an invertible norm;
* norms ``A_i = (rho_i det F_i)^(1/d) F_i^-1`` (cluster volumes ``rho_i`` = 1) and squared distances
  ``D²_ik = (x_k - v_i)ᵀ A_i (x_k - v_i)``;
* memberships ``u_ik = 1 / Σ_j (D²_ik / D²_jk)^(1/(m-1))`` (a point on a centre belongs to it alone).

The objective ``J = Σ_ik u_ik^m D²_ik`` does not increase from one iteration to the next without the
regularisation (each step minimises J in its own variables under the volume constraint); the result
keeps its history. Deterministic for a seed: the first centres are k-means++ picks among the samples (Arthur
and Vassilvitskii), drawn from it, and the first memberships their fuzzy c-means memberships. Random first
memberships, the textbook start, put every centre near the data's mean; in the 28 dimensions of the FR3's
samples the clusters never part from there (every rule the same model, measured).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.errors import ConfigError


@dataclass(frozen=True)
class GKResult:
    """centers: shape (c, d); covariances: the regularised F_i, shape (c, d, d); memberships: U, shape
    (c, N); objective: J after each iteration; converged: the memberships moved less than the tolerance."""

    centers: np.ndarray
    covariances: np.ndarray
    memberships: np.ndarray
    objective: list[float]
    converged: bool


def _regularised(F: np.ndarray, data_cov: np.ndarray, gamma: float, beta: float) -> np.ndarray:
    """F (c, d, d) blended with ``gamma`` times the identity scaled to the data covariance's volume,
    ``(1 - gamma) F + gamma det(F_0)^(1/d) I``, then its eigenvalues kept above 1/beta of its largest."""
    d = F.shape[-1]
    if gamma > 0.0:
        F = (1.0 - gamma) * F + gamma * np.linalg.det(data_cov) ** (1.0 / d) * np.eye(d)
    w, V = np.linalg.eigh(F)
    w = np.maximum(w, w[:, -1:] / beta)
    return (V * w[:, None, :]) @ np.swapaxes(V, -1, -2)


def _initial_memberships(X: np.ndarray, c: int, m: float, rng: np.random.Generator) -> np.ndarray:
    """Fuzzy c-means memberships (c, N) of the samples to ``c`` k-means++ centres picked among them."""
    centres = [X[rng.integers(len(X))]]
    d2 = ((X - centres[0]) ** 2).sum(axis=1)
    for _ in range(c - 1):
        total = d2.sum()
        pick = rng.choice(len(X), p=d2 / total) if total > 0 else rng.integers(len(X))
        centres.append(X[pick])
        d2 = np.minimum(d2, ((X - X[pick]) ** 2).sum(axis=1))
    D2 = ((X[None, :, :] - np.asarray(centres)[:, None, :]) ** 2).sum(axis=2)  # (c, N)
    return _memberships(D2, m)


def _memberships(D2: np.ndarray, m: float) -> np.ndarray:
    """``u_ik = 1 / Σ_j (D²_ik / D²_jk)^(1/(m-1))`` of squared distances D2 (c, N); a sample on a centre
    belongs to it alone (shared among the centres it sits on)."""
    zero = D2 <= np.finfo(float).tiny
    with np.errstate(divide="ignore", invalid="ignore"):  # inf / inf on a centre: set just below
        inv = D2 ** (-1.0 / (m - 1.0))
        new = inv / inv.sum(axis=0)
    hit = zero.any(axis=0)
    if hit.any():
        new[:, hit] = zero[:, hit] / zero[:, hit].sum(axis=0)
    return new


def gustafson_kessel(X: np.ndarray, c: int, *, m: float = 2.0, seed: int = 0, tol: float = 1e-6,
                     max_iter: int = 300, gamma: float = 0.0, beta: float = 1e15,
                     on_iteration=None) -> GKResult:
    """Cluster the rows of ``X`` (N, d) into ``c`` fuzzy clusters (module docstring). ``tol``: stop when no
    membership moved more than this; ``on_iteration(i, J)``: called after each iteration (a progress bar).
    Raises ConfigError in one line for too few samples, ``c`` < 2, ``m`` <= 1 or non-finite data."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ConfigError(f"clustering needs samples as rows of shape (N, d), got shape {X.shape}")
    N, d = X.shape
    if c < 2:
        raise ConfigError(f"clustering needs at least 2 clusters, got {c}")
    if N < c * (d + 1):
        raise ConfigError(f"{N} samples are too few for {c} clusters in {d} dimensions (need at least {c * (d + 1)})")
    if not m > 1.0:
        raise ConfigError(f"the fuzziness m = {m} must be > 1")
    if not np.isfinite(X).all():
        raise ConfigError("the samples hold values that are not finite")
    if not 0.0 <= gamma < 1.0 or not beta > 1.0:
        raise ConfigError(f"gamma = {gamma} must lie in [0, 1) and beta = {beta} be > 1")
    U = _initial_memberships(X, c, m, np.random.default_rng(seed))
    data_cov = np.cov(X, rowvar=False).reshape(d, d)
    history: list[float] = []
    converged = False
    for i in range(max_iter):
        W = U**m  # (c, N)
        weight = W.sum(axis=1)  # (c,)
        V = (W @ X) / weight[:, None]  # (c, d)
        diff = X[None, :, :] - V[:, None, :]  # (c, N, d)
        F = np.einsum("ck,cki,ckj->cij", W, diff, diff) / weight[:, None, None]
        F = _regularised(F, data_cov, gamma, beta)
        A = np.linalg.det(F)[:, None, None] ** (1.0 / d) * np.linalg.inv(F)
        D2 = np.maximum(np.einsum("cki,cij,ckj->ck", diff, A, diff), 0.0)
        history.append(float((W * D2).sum()))  # J at these centres and norms, with the memberships they came from
        new = _memberships(D2, m)
        moved = float(np.abs(new - U).max())
        U = new
        if on_iteration is not None:
            on_iteration(i, history[-1])
        if moved < tol:
            converged = True
            break
    W = U**m
    V = (W @ X) / W.sum(axis=1)[:, None]
    diff = X[None, :, :] - V[:, None, :]
    F = _regularised(np.einsum("ck,cki,ckj->cij", W, diff, diff) / W.sum(axis=1)[:, None, None], data_cov, gamma, beta)
    return GKResult(V, F, U, history, converged)
