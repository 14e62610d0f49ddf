"""The interval type-2 Takagi–Sugeno fuzzy model of an arm's dynamics (docs/FUZZY.md), identified by
``tdpa identify`` (tdpa/identify.py) and evaluated cheaply enough for 1 kHz.

The samples are ``x = [q̈, q̇, q]`` [rad/s², rad/s, rad], shape (3n,), and ``y = τ`` [N·m], shape (n,): the
torque without gravity, with any known external torque. Each output joint a has its own rule base
(a multi-input single-output model, as Babuška identifies a MIMO system): rule l of joint a reads

    IF (q̈_a, q̇_a, q_a) is Ã_a^l
    THEN ỹ_a^l = ẽ_a^l + m_a^l · q̈ + c_a^l · q̇ + d_a^l · q + f_a^l · tanh(q̇_a / ε),

so the consequents couple every joint, as the rows of M, C, D and E in ``M q̈ + C q̇ + D q + E = τ``, while
the antecedent sits on a few inputs of x (``inputs``; by default the joint's own three). The last term is
ours, not the paper's: the joint's dry (Coulomb) friction, which jumps by twice its size where q̇_a changes
sign, a step that linear consequents blend over many rules and still miss (docs/FUZZY.md: on the FR3 it is
most of the error). The crisp E holds it at the x asked; ``friction_eps`` ε = 0 leaves it out (the paper's
model, f = 0).

* the type-1 membership from the rule's centre ``c_a^l`` and norm ``A_a^l`` on the z-scored inputs,
  ``μ = 1 / Σ_j (d_l² / d_j²)^(1/(m-1))`` with ``d_l² = (x̃ - c_l)ᵀ A_l (x̃ - c_l)``;
* the interval ``[max(0, μ - b), min(1, μ + b)]`` with ``b = Δμ_a^l · min(1, μ / α)``: the blur radius Δμ within
  the rule's support, ramped down to 0 below ``α`` (``blur_support``). The paper blurs every rule by Δμ; but
  an FCM membership is never 0, so every far rule then weighs Δμ, and its local model, extrapolated far from
  its data, spoils the blend (docs/FUZZY.md: the FR3's held-out error grows from 0.08 to 2.7 at Δμ = 0.1).
  The ramp keeps the blend continuous in x;
* the lower and upper consequents, which differ only in their intercept, by ``± Δy_a``: the paper's two
  weighted fits of ``y ∓ Δy`` give exactly this, because the regressors hold the constant.

Type reduction as the paper writes it (no Karnik–Mendel switch points): ``y_lo = Σ μ_lo y_lo^l / Σ μ_lo``,
``y_up`` likewise, and the crisp ``y = (y_lo + y_up) / 2``; the crisp ``M, C, D, E`` are the same blends
of the rule matrices, with half-widths ``(X_up - X_lo) / 2``.

Decentralised (``decentralize`` "diag" or "rga"): only the diagonals of M, C and D, each divided by its
relative gain ``λ_aa`` (1 for "diag"); the off-diagonal coupling is then what the RGA compensates.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from common.errors import ConfigError, EnvironmentFailure

_TINY = np.finfo(float).tiny
DECENTRALIZE: tuple[str, ...] = ("full", "diag", "rga")
_ARRAYS = ("x_mean", "x_std", "inputs", "centers", "norms", "blur_mu", "coef", "blur_y", "rga")
BLUR_SUPPORT = 0.1  # α: below this membership a rule's blur ramps down to 0


def coulomb(dq: np.ndarray, eps: float) -> np.ndarray:
    """The friction term's regressor ``tanh(q̇ / ε)`` of dq [rad/s] for ε [rad/s]; zeros when ε = 0 (no term)."""
    return np.tanh(dq / eps) if eps > 0.0 else np.zeros_like(dq)


class Crisp(NamedTuple):
    """The crisp model at one x: M [N·m·s²/rad], C [N·m·s/rad], D [N·m/rad], shape (n, n) each (diagonal when
    decentralised), E [N·m], shape (n,), which holds the friction term ``F tanh(q̇ / ε)`` at x; their
    half-widths ``dM, dC, dD, dE`` (the type-2 interval); and F [N·m], shape (n,), the dry friction's size."""

    M: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    dM: np.ndarray
    dC: np.ndarray
    dD: np.ndarray
    dE: np.ndarray
    F: np.ndarray


@dataclass(frozen=True)
class FuzzyModel:
    """x_mean, x_std: the z-score of x, shape (3n,); inputs: the columns of x each joint's antecedent reads,
    shape (n, k) (its own (q̈_a, q̇_a, q_a) by default); centers: per joint and rule, on those z-scored inputs,
    shape (n, c, k); norms: A_a^l, shape (n, c, k, k); m: the fuzzifier; blur_mu: Δμ_a^l,
    shape (n, c); coef: the type-1 consequents in x's units, intercept first and the friction term's f_a^l last,
    shape (n, c, 2 + 3n); friction_eps: ε [rad/s] of the friction term, 0 for none; blur_y: Δy_a [N·m],
    shape (n,); rga: λ_aa of the decentralisation (ones when none), shape (n,);
    decentralize: one of :data:`DECENTRALIZE`; blur_support: α (module docstring); info: the settings, sources
    and joint names (JSON-able)."""

    x_mean: np.ndarray
    x_std: np.ndarray
    inputs: np.ndarray
    centers: np.ndarray
    norms: np.ndarray
    m: float
    blur_mu: np.ndarray
    coef: np.ndarray
    blur_y: np.ndarray
    rga: np.ndarray
    friction_eps: float = 0.0
    decentralize: str = "full"
    blur_support: float = BLUR_SUPPORT
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.decentralize not in DECENTRALIZE:
            raise ConfigError(f"decentralize = '{self.decentralize}' is not one of {', '.join(DECENTRALIZE)}")
        n, c, k = self.centers.shape
        want = {"x_mean": (3 * n,), "x_std": (3 * n,), "inputs": (n, k), "centers": (n, c, k), "norms": (n, c, k, k),
                "blur_mu": (n, c), "coef": (n, c, 2 + 3 * n), "blur_y": (n,), "rga": (n,)}
        bad = [key for key, shape in want.items() if getattr(self, key).shape != shape]
        if bad:
            raise ConfigError(f"a fuzzy model of {n} joints and {c} rules has arrays of other shapes: {', '.join(bad)}")
        if not (self.m > 1.0 and 0.0 < self.blur_support <= 1.0 and self.friction_eps >= 0.0):
            raise ConfigError(f"a fuzzy model needs m > 1, blur_support in (0, 1] and friction_eps >= 0, got {self.m}, "
                              f"{self.blur_support} and {self.friction_eps}")
        if self.inputs.dtype.kind not in "iu" or self.inputs.min() < 0 or self.inputs.max() >= 3 * n:
            raise ConfigError(f"a fuzzy model's antecedent inputs must be columns of x (0 to {3 * n - 1})")

    @property
    def n_dof(self) -> int:
        return self.centers.shape[0]

    @property
    def rules(self) -> int:
        return self.centers.shape[1]

    def rule_inertias(self) -> np.ndarray:
        """Each rule's own inertia on each joint, the q̈_a coefficient of joint a's consequent ``M^l_aa`` [kg·m²]
        (scaled by 1/λ_aa, as :meth:`crisp` scales a decentralised M), shape (c, n)."""
        n = self.n_dof
        return (self.coef[np.arange(n), :, 1 + np.arange(n)] / self.rga[:, None]).T

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """The friction term's regressor of dq [rad/s] (:func:`coulomb`), shape (n,) or (N, n)."""
        return coulomb(dq, self.friction_eps)

    def memberships(self, x: np.ndarray) -> np.ndarray:
        """The type-1 memberships μ_a^l(x), shape (n, c) for x of shape (3n,), or (n, c, N) for (N, 3n); they
        sum to 1 over the rules."""
        xs = (np.atleast_2d(x) - self.x_mean) / self.x_std  # (N, 3n)
        own = xs[:, self.inputs]  # (N, n, k)
        diff = own[:, :, None, :] - self.centers[None]  # (N, n, c, k)
        d2 = np.maximum(np.einsum("kacI,acIJ,kacJ->kac", diff, self.norms, diff), 0.0)
        zero = d2 <= _TINY
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = d2 ** (-1.0 / (self.m - 1.0))
            mu = inv / inv.sum(axis=2, keepdims=True)
        hit = zero.any(axis=2)
        if hit.any():  # a sample on a centre belongs to it (shared among the centres it sits on)
            mu[hit] = zero[hit] / zero[hit].sum(axis=1, keepdims=True)
        mu = np.moveaxis(mu, 0, -1)  # (n, c, N)
        return mu[:, :, 0] if np.ndim(x) == 1 else mu

    def interval(self, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The blurred memberships (μ_lo, μ_up) of ``mu``, shape (n, c) or (n, c, N)."""
        radius = self.blur_mu if mu.ndim == 2 else self.blur_mu[:, :, None]
        blur = radius * np.minimum(1.0, mu / self.blur_support)
        return np.maximum(mu - blur, 0.0), np.minimum(mu + blur, 1.0)

    def _weights(self, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The normalised lower and upper rule weights of ``mu`` (n, c[, N])."""
        lo, up = self.interval(mu)
        return (lo / np.maximum(lo.sum(axis=1, keepdims=True), _TINY),
                up / np.maximum(up.sum(axis=1, keepdims=True), _TINY))

    def predict(self, x: np.ndarray, *, type1: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, y_lo, y_up) [N·m] at x: shape (n,) each for x of shape (3n,), or (N, n) for (N, 3n). ``type1``:
        the type-1 model instead (the memberships unblurred, no Δy), for which y_lo = y_up = y."""
        single = np.ndim(x) == 1
        X = np.atleast_2d(x)
        mu = self.memberships(X)  # (n, c, N)
        n = self.n_dof
        local = (np.einsum("acr,kr->ack", self.coef[:, :, 1:-1], X) + self.coef[:, :, :1]
                 + self.coef[:, :, -1:] * self.friction(X[:, n:2 * n]).T[:, None, :])  # (n, c, N)
        if type1:
            y = np.einsum("ack,ack->ka", mu, local)
            lo = up = y
        else:
            w_lo, w_up = self._weights(mu)
            lo = np.einsum("ack,ack->ka", w_lo, local) - self.blur_y
            up = np.einsum("ack,ack->ka", w_up, local) + self.blur_y
            y = 0.5 * (lo + up)
        return (y[0], lo[0], up[0]) if single else (y, lo, up)

    def crisp(self, x: np.ndarray) -> Crisp:
        """The crisp M, C, D, E at one x [rad/s², rad/s, rad], shape (3n,), with their half-widths; diagonal
        (and scaled by 1/λ_aa) when the model is decentralised."""
        n = self.n_dof
        w_lo, w_up = self._weights(self.memberships(x))  # (n, c)
        lo = np.einsum("ac,acr->ar", w_lo, self.coef)  # (n, 2 + 3n): row a of [E | M | C | D | f]
        up = np.einsum("ac,acr->ar", w_up, self.coef)
        mid, half = 0.5 * (lo + up), 0.5 * np.abs(up - lo)
        phi = self.friction(x[n:2 * n])
        E, dE = mid[:, 0] + mid[:, -1] * phi, half[:, 0] + half[:, -1] * np.abs(phi) + self.blur_y
        blocks = [(mid[:, 1 + i * n:1 + (i + 1) * n], half[:, 1 + i * n:1 + (i + 1) * n]) for i in range(3)]
        if self.decentralize != "full":
            # the coupling at the operating point (the training mean of x) moves into E: the intercepts of a full
            # fit balance Σ_b D_ab q_b about it, which is large at the FR3's q4 = -1.57 rad
            for i, (b, _) in enumerate(blocks):
                E = E + (b - np.diag(np.diag(b))) @ self.x_mean[i * n:(i + 1) * n]
            blocks = [(np.diag(np.diag(b) / self.rga), np.diag(np.abs(np.diag(h) / self.rga))) for b, h in blocks]
        (M, dM), (C, dC), (D, dD) = blocks
        return Crisp(M, C, D, E, dM, dC, dD, dE, mid[:, -1])

    def save(self, path: Path) -> Path:
        """Write the model to ``path`` (.npz); the same model gives the same bytes."""
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(path, "wb") as f:
                np.savez(f, **{k: getattr(self, k) for k in _ARRAYS}, m=np.float64(self.m),
                         blur_support=np.float64(self.blur_support), friction_eps=np.float64(self.friction_eps),
                         decentralize=np.array(self.decentralize), info=np.array(json.dumps(self.info, sort_keys=True)))
        except OSError as exc:
            raise EnvironmentFailure(f"cannot write the fuzzy model {path}: {exc.strerror}") from None
        return path

    @classmethod
    def load(cls, path: str | Path, *, joints: list[str] | None = None, arm: str | None = None) -> "FuzzyModel":
        """The model in ``path``; a ConfigError in one line if it is not one, or if ``joints`` (the robot's
        joint names, in order) or ``arm`` (the digest of its dynamics, common.control.dynamics.Arm.digest)
        are not those it was identified on: another robot's model."""
        try:
            data = np.load(path, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise ValueError("not an .npz archive")
            with data:
                arrays = {k: data[k] for k in (*_ARRAYS, "m", "blur_support", "friction_eps", "decentralize", "info")}
            model = cls(*(arrays[k] for k in _ARRAYS[:5]), float(arrays["m"]), *(arrays[k] for k in _ARRAYS[5:]),
                        friction_eps=float(arrays["friction_eps"]), decentralize=str(arrays["decentralize"]),
                        blur_support=float(arrays["blur_support"]),
                        info=json.loads(str(arrays["info"])))
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"'{path}' is not a fuzzy model ({type(exc).__name__})") from None
        if joints is not None and (model.n_dof != len(joints) or model.info.get("joints", list(joints)) != list(joints)):
            raise ConfigError(f"the fuzzy model '{path}' is of {model.n_dof} joints "
                              f"({', '.join(model.info.get('joints', []))}); this robot has {len(joints)} "
                              f"({', '.join(joints)})")
        if arm is not None and model.info.get("arm", arm) != arm:
            raise ConfigError(f"the fuzzy model '{path}' was identified on another arm (its links' masses, inertias "
                              "or joints' friction differ)")
        return model
