"""Identifying the interval type-2 T–S fuzzy model (common/physics/fuzzy_model.py) from run logs: ``tdpa identify``.

Samples (:func:`samples_of`): from each run's log, ``x(k) = [q̈(k), q̇(k), q(k)]`` and ``y(k) = τ(k)``, the torque
applied during step k after the rate limit and the clamp (``tau_applied``), plus the run's known push
(``tau_push``: a human's torque on a master) and the contact torque (zero: a run with contact is refused).
``q̈(k) = (q̇(k+1) - q̇(k)) / ts`` is the acceleration step k produced: the forward difference belongs to τ(k).
The last ``holdout`` share of each run is held out (time order: no leakage between neighbours).

The pipeline (:func:`identify`), per output joint a (its own rule base, docs/FUZZY.md):

1. z-score every dimension of x and y (the model keeps x's);
2. Gustafson–Kessel clustering (tdpa/gustafson_kessel.py) of every ``subsample``-th training sample of the
   joint's own ``z_a = [q̈_a, q̇_a, q_a, y_a]``;
3. the antecedents on x, which the runtime needs: each cluster's centre and the x-block of its fuzzy
   covariance, ``A = det(F_x)^(1/3) F_x^-1``, give μ_a^l(x) for every sample;
4. the blur radius Δμ: a number, or "auto", the 90 % quantile of what the projection moved, ``|μ(z) - μ(x)|``;
5. weighted least squares per rule of ``y_a`` on ``[1, x, tanh(q̇_a / ε)]`` (the last: the joint's dry friction,
   ours), with μ_a^l(x) as weights and a ridge on the z-scored regressors (:func:`_fit`);
6. Δy: a number, or "auto", the 95 % quantile of the type-1 fit's ``|residual|`` on the training samples;
7. the decentralisation of the crisp model: "full" (the default) keeps M, C, D whole; "diag" keeps their
   diagonals; "rga" divides each
   diagonal by the relative gain ``λ_aa`` of ``Λ = D̄ ⊗ D̄^-T`` (D̄: the crisp D averaged over the training
   samples), and falls back to "diag" with a warning when D̄ is ill-conditioned (cond > 1e6) or a relative
   gain is not positive (Bristol's rule: a loop whose gain changes sign when the others close cannot be
   decentralised on its own).

The report (:func:`identify`'s second value) holds the held-out figures: the normalised RMS error (RMS
error over the output's standard deviation) per joint of the type-2 model, of its type-1 core, of both
decentralised models ("diag", and "rga" unless it falls back) and of a single linear model (c = 1), the interval's coverage and mean width, and the
clustering's objective histories. The rigid-body model's figures need the robot's MJCF (:func:`rigid_body_nrmse`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from common.errors import ConfigError
from common.control.dynamics import FRICTION_EPS_RAD_S, Arm, RigidBodyDynamics
from common.physics.fuzzy_model import DECENTRALIZE, FuzzyModel, coulomb
from common.runtime.runlog import load
from tdpa.gustafson_kessel import gustafson_kessel

_STD_FLOOR = 1e-12  # a dimension that does not vary is scaled by 1
CONTACT_TOL_NM = 1e-9  # [N·m] a contact torque above this in any row: the run touched something
RGA_COND_MAX = 1e6
RIDGE = 1e-3  # each rule's ridge relative to its weight (_fit): docs/FUZZY.md measures it


@dataclass(frozen=True)
class Samples:
    """x [rad/s², rad/s, rad], shape (N, 3n); y [N·m], shape (N, n); train: the rows fitted on, shape (N,);
    sources: the run folders; ts_s: the control period [s]."""

    x: np.ndarray
    y: np.ndarray
    train: np.ndarray
    sources: list[str]
    ts_s: float


def samples_of(runs: list[Path], holdout: float) -> Samples:
    """The identification samples of ``runs`` (module docstring): a ConfigError in one line for a run with
    contact, a log of every other row, runs of different arms or periods, or a log from before tau_applied."""
    if not 0.0 < holdout < 1.0:
        raise ConfigError(f"holdout = {holdout} must lie in (0, 1)")
    xs, ys, train, sources, period = [], [], [], [], None
    for run in runs:
        a = load(run)
        t, q, dq = np.asarray(a["t"]), np.asarray(a["q_r"]), np.asarray(a["dq_r"])
        tau = np.asarray(a["tau_applied"])
        if len(t) < 3:
            raise ConfigError(f"{run}: {len(t)} rows are too few to identify from")
        if np.isnan(tau).any():
            raise ConfigError(f"{run}: its log has no tau_applied (a run of an earlier version); run it again")
        ext = np.asarray(a["tau_ext_true"])
        touching = np.abs(ext).max(axis=1) > CONTACT_TOL_NM
        if touching.any():
            raise ConfigError(f"{run}: the arm touches its environment in {int(touching.sum())} rows (from "
                              f"t = {t[touching.argmax()]:.3f} s); identify from free-space runs, e.g. planar-excite")
        ts = float(np.median(np.diff(t)))
        if not np.allclose(np.diff(t), ts, rtol=1e-6, atol=1e-9):
            raise ConfigError(f"{run}: its rows are not one per cycle (a log of every N-th cycle, or gaps); "
                              "identification needs consecutive cycles (--log-every 1)")
        if period is not None and (abs(ts - period) > 1e-12 or q.shape[1] != xs[0].shape[1] // 3):
            raise ConfigError(f"{run}: another arm or period than {sources[0]} ({q.shape[1]} joints at {ts} s)")
        period = ts
        push = np.asarray(a["tau_push"]) if "tau_push" in a else np.zeros_like(tau)
        ddq = (dq[1:] - dq[:-1]) / ts
        xs.append(np.hstack([ddq, dq[:-1], q[:-1]]))
        ys.append((tau + push + ext)[:-1])
        rows = len(ddq)
        train.append(np.arange(rows) < int(round(rows * (1.0 - holdout))))
        sources.append(str(Path(run).resolve()))
    return Samples(np.vstack(xs), np.vstack(ys), np.concatenate(train), sources, period)


def nrmse(pred: np.ndarray, y: np.ndarray) -> np.ndarray:
    """RMS error over the output's standard deviation, per column, shape (n,)."""
    return np.sqrt(np.mean((pred - y) ** 2, axis=0)) / np.maximum(y.std(axis=0), _STD_FLOOR)


def _wls(xr: np.ndarray, y: np.ndarray, w: np.ndarray, penalty: float | np.ndarray) -> np.ndarray:
    """Coefficients (n_r,) of y (N,) on the regressors xr (N, n_r) with weights w (N,) and the ridge ``penalty``
    on each coefficient's square, a number or shape (n_r,)."""
    xw = xr * w[:, None]
    return np.linalg.solve(xr.T @ xw + np.diag(np.broadcast_to(penalty, xr.shape[1])), xw.T @ y)


def _fit(xr: np.ndarray, y: np.ndarray, w: np.ndarray, ridge: float, scale: np.ndarray, friction: bool) -> np.ndarray:
    """A consequent's coefficients, shape (2 + 3n,), on the regressors ``xr`` = [1, x, tanh(q̇_a / ε)], shape
    (N, 2 + 3n), of standard deviations ``scale`` (n_r,): the ridge ``ridge`` × Σw on every coefficient but the
    intercept, as if the regressors were z-scored (so it shrinks each term by its share of the data, whatever
    its units). Without the ``friction`` term its coefficient is 0 and its column is left out of the fit."""
    penalty = ridge * w.sum() * np.concatenate([[0.0], scale[1:] ** 2])
    if friction:
        return _wls(xr, y, w, penalty)
    return np.append(_wls(xr[:, :-1], y, w, penalty[:-1]), 0.0)


def _projected_memberships(centers: np.ndarray, norms: np.ndarray, m: float, own: np.ndarray) -> np.ndarray:
    """μ (c, N) of the z-scored inputs ``own`` (N, k) for the rules' centres (c, k) and norms (c, k, k)."""
    diff = own[None, :, :] - centers[:, None, :]
    d2 = np.maximum(np.einsum("cki,cij,ckj->ck", diff, norms, diff), np.finfo(float).tiny)
    inv = d2 ** (-1.0 / (m - 1.0))
    return inv / inv.sum(axis=0)


def _radius(value: float | str, what: str, auto: Callable[[], np.ndarray], size: int, upper: float) -> np.ndarray:
    if value == "auto":
        return auto()
    if isinstance(value, (int, float)) and 0.0 <= value <= upper:
        return np.full(size, float(value))
    raise ConfigError(f"{what} = {value!r} must be 'auto' or a number in [0, {upper:g}]")


def identify(s: Samples, *, rules: int = 9, m: float = 1.25, blur_mu: float | str = 0.1, blur_y: float | str = "auto",
             decentralize: str = "full", friction_eps: float = FRICTION_EPS_RAD_S, ridge: float = RIDGE,
             subsample: int = 10, gamma: float = 0.0, seed: int = 0,
             joints: list[str] | None = None, arm: str | None = None, on_progress: Callable[[int, int, int], None] | None = None
             ) -> tuple[FuzzyModel, dict[str, Any]]:
    """The model of ``s`` and its held-out report (module docstring). Deterministic for a seed.
    ``on_progress(a, n, i)``: called after iteration i of joint a's clustering, of n joints (a progress bar)."""
    if decentralize not in DECENTRALIZE:
        raise ConfigError(f"decentralize = '{decentralize}' is not one of {', '.join(DECENTRALIZE)}")
    if subsample < 1 or not ridge >= 0.0 or not friction_eps >= 0.0:
        raise ConfigError(f"subsample = {subsample} must be >= 1, ridge = {ridge} >= 0 and friction_eps = "
                          f"{friction_eps} >= 0")
    x, y, tr = s.x, s.y, s.train
    n = y.shape[1]
    need = rules * (3 * n + 3)  # every rule's weighted fit needs more samples than its coefficients
    if tr.sum() < need * subsample or (~tr).sum() < 2:
        raise ConfigError(f"{len(x)} samples are too few for {rules} rules on {n} joints (need at least "
                          f"{need * subsample} to fit and 2 to hold out)")
    x_mean, x_std = x[tr].mean(axis=0), np.maximum(x[tr].std(axis=0), _STD_FLOOR)
    y_mean, y_std = y[tr].mean(axis=0), np.maximum(y[tr].std(axis=0), _STD_FLOOR)
    xs, ys = (x - x_mean) / x_std, (y - y_mean) / y_std
    xr = np.hstack([np.ones((len(x), 1)), x])  # the regressors, in x's units
    fit_f = friction_eps > 0.0
    phi = coulomb(x[:, n:2 * n], friction_eps)  # joint a's friction regressor is column a
    inputs = np.arange(n)[:, None] + n * np.arange(3)[None, :]  # joint a's own (q̈_a, q̇_a, q_a), shape (n, 3)
    k = inputs.shape[1]
    centers, norms, radii, coef, objectives = [], [], [], [], []
    for a in range(n):
        cols = inputs[a]
        z = np.column_stack([xs[:, cols], ys[:, a]])[tr]
        tick = None if on_progress is None else (lambda i, _J, a=a: on_progress(a, n, i))
        gk = gustafson_kessel(z[::subsample], rules, m=m, seed=seed, gamma=gamma, tol=1e-5, on_iteration=tick)
        fx = gk.covariances[:, :k, :k]
        A = np.linalg.det(fx)[:, None, None] ** (1.0 / k) * np.linalg.inv(fx)
        mu = _projected_memberships(gk.centers[:, :k], A, m, xs[:, cols])  # (c, N)
        radii.append(_radius(blur_mu, "blur_mu", lambda: np.quantile(
            np.abs(gk.memberships - mu[:, tr][:, ::subsample]), 0.9, axis=1), rules, 1.0))
        xa = np.column_stack([xr, phi[:, a]])[tr]
        scale = xa.std(axis=0)
        coef.append(np.stack([_fit(xa, y[tr, a], mu[l, tr], ridge, scale, fit_f) for l in range(rules)]))
        centers.append(gk.centers[:, :k])
        norms.append(A)
        objectives.append(gk.objective)
    shell = FuzzyModel(x_mean, x_std, inputs, np.stack(centers), np.stack(norms), m, np.stack(radii), np.stack(coef),
                       np.zeros(n), np.ones(n), friction_eps=friction_eps)
    type1_train = shell.predict(x[tr], type1=True)[0]
    dy = _radius(blur_y, "blur_y", lambda: np.quantile(np.abs(y[tr] - type1_train), 0.95, axis=0), n, np.inf)
    shell = dataclasses.replace(shell, blur_y=dy)
    lam, cond, why = _rga(shell, x[tr][::subsample])
    used = decentralize
    if decentralize == "rga" and why:
        warnings.warn(f"the RGA of D falls back to 'diag': {why}; gravity is compensated, so little in τ depends on q "
                      "and D is mostly fitting noise", stacklevel=2)
        used = "diag"
    info = {"rules": rules, "m": m, "blur_mu": blur_mu, "blur_y": blur_y, "decentralize": decentralize,
            "decentralize_used": used, "friction_eps": friction_eps, "ridge": ridge, "subsample": subsample,
            "gamma": gamma, "seed": seed,
            "ts_s": s.ts_s, "sources": s.sources, "joints": list(joints or [f"joint{a + 1}" for a in range(n)]),
            **({"arm": arm} if arm else {})}
    model = dataclasses.replace(shell, rga=lam if used == "rga" else np.ones(n), decentralize=used, info=info)
    report = _report(shell, s, ridge, objectives)
    report.update(decentralize=used, decentralize_asked=decentralize, D_condition=cond,
                  rga=None if why else lam.tolist(), rga_fallback=why or None,
                  nrmse_decentralized={"diag": _nrmse_of(dataclasses.replace(shell, decentralize="diag"), s),
                                       "rga": None if why else _nrmse_of(dataclasses.replace(
                                           shell, rga=lam, decentralize="rga"), s)})
    return model, report


def _rga(model: FuzzyModel, x: np.ndarray) -> tuple[np.ndarray, float, str]:
    """The relative gains λ_aa (n,) of D̄ (the crisp D averaged over the samples ``x``), its condition number, and
    why the RGA cannot decentralise it ("" if it can): D̄ ill-conditioned, or a relative gain not positive."""
    n = model.n_dof
    D = np.mean([model.crisp(row).D for row in x], axis=0)
    cond = float(np.linalg.cond(D))
    if not cond <= RGA_COND_MAX:
        return np.ones(n), cond, f"D is ill-conditioned (cond {cond:.3g} > {RGA_COND_MAX:g})"
    lam = np.diag(D * np.linalg.inv(D).T).copy()
    if not np.all(lam > 0.0):
        return lam, cond, f"relative gains {', '.join(f'{v:.3g}' for v in lam)} are not all positive"
    return lam, cond, ""


def _report(full: FuzzyModel, s: Samples, ridge: float, objectives: list[list[float]]) -> dict[str, Any]:
    """The held-out figures of the model ``full`` (not decentralised; module docstring)."""
    x, y, tr = s.x, s.y, s.train
    xh, yh = x[~tr], y[~tr]
    pred, lo, up = full.predict(xh)
    type1 = full.predict(xh, type1=True)[0]
    n = full.n_dof
    phi = full.friction(x[:, n:2 * n])
    xr = [np.column_stack([np.ones(len(x)), x, phi[:, a]]) for a in range(n)]  # c = 1: one rule of the same form
    linear = np.column_stack([xr[a][~tr] @ _fit(xr[a][tr], y[tr, a], np.ones(int(tr.sum())), ridge,
                                                xr[a][tr].std(axis=0), full.friction_eps > 0.0) for a in range(n)])
    inside = (yh >= lo) & (yh <= up)
    err = nrmse(pred, yh)
    lin = nrmse(linear, yh)
    return {
        "samples": len(x), "held_out": int((~tr).sum()), "sources": s.sources,
        "nrmse": err.tolist(), "nrmse_type1": nrmse(type1, yh).tolist(), "nrmse_linear": lin.tolist(),
        "improvement_over_linear": (1.0 - err / lin).tolist(),
        "interval_coverage": float(inside.mean()), "interval_coverage_per_joint": inside.mean(axis=0).tolist(),
        "interval_width_mean_nm": (up - lo).mean(axis=0).tolist(), "blur_mu": full.blur_mu.tolist(),
        "blur_y_nm": full.blur_y.tolist(),
        "gk_objective_monotone": all(bool(np.all(np.diff(o) <= 1e-9 * np.abs(np.asarray(o[:-1])))) for o in objectives),
        "gk_iterations": [len(o) for o in objectives],
    }


def _nrmse_of(model: FuzzyModel, s: Samples) -> list[float]:
    """The held-out normalised RMS error per joint of the crisp model ``M q̈ + C q̇ + D q + E`` (decentralised if
    ``model`` is)."""
    n = model.n_dof
    pred = []
    for x in s.x[~s.train]:
        c = model.crisp(x)
        pred.append(c.M @ x[:n] + c.C @ x[n:2 * n] + c.D @ x[2 * n:] + c.E)
    return nrmse(np.array(pred), s.y[~s.train]).tolist()


def rigid_body_nrmse(s: Samples, mjcf: Path) -> list[float]:
    """The held-out normalised RMS error per joint of the rigid-body model (common.control.dynamics.RigidBodyDynamics:
    Pinocchio with the MJCF's armature and damping, plus its joints' dry friction as a Coulomb term)."""
    rbd = RigidBodyDynamics(mjcf)
    n = s.y.shape[1]
    xh, yh = s.x[~s.train], s.y[~s.train]
    pred = []
    for r in xh:
        M, h, _ = rbd.terms(r[2 * n:], r[n:2 * n], r[:n])
        pred.append(M @ r[:n] + h)
    return nrmse(np.array(pred), yh).tolist()


def _cost_us(model: FuzzyModel, x: np.ndarray, calls: int = 2000) -> float:
    """The mean wall time of one ``model.crisp(x)`` [µs] on this machine (what a 1 kHz observer pays per step)."""
    start = time.perf_counter()
    for _ in range(calls):
        model.crisp(x)
    return (time.perf_counter() - start) / calls * 1e6


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _mjcf(runs: list[Path], given: Path | None) -> Path:
    """The arm's MJCF: ``given``, else the one the first run's summary names (an excitation run's ``model``)."""
    if given is not None:
        return given
    try:
        return Path(json.loads((Path(runs[0]) / "summary.json").read_text(encoding="utf-8"))["model"])
    except (OSError, ValueError, KeyError, TypeError):  # TypeError: a summary that is not an object
        raise ConfigError(f"{runs[0]}: its summary names no robot model; give it with --model MJCF") from None


def run_identify(runs: list[Path], out: Path, *, model_path: Path | None = None, holdout: float = 0.2,
                 validate: list[Path] = (), **settings) -> dict[str, Any]:
    """``tdpa identify``: identify from ``runs`` (settings: :func:`identify`'s), add the rigid-body model's figures
    and those on the ``validate`` runs (held out whole: other trajectories), write ``out`` (the model) and
    ``out`` with ``.report.json``, and return the report."""
    arm = Arm(_mjcf(runs, model_path))
    try:
        joints = arm.joints()
    except ValueError as exc:
        raise ConfigError(f"--model '{arm.mjcf}': MuJoCo cannot load it: {' '.join(str(exc).split())}") from None
    s = samples_of(runs, holdout)
    if len(joints) != s.y.shape[1]:
        raise ConfigError(f"the runs are of {s.y.shape[1]} joints, the model '{arm.mjcf}' has {len(joints)}")
    model, report = identify(s, joints=joints, arm=arm.digest(), **settings)
    report["nrmse_rbd"] = rigid_body_nrmse(s, arm.mjcf)
    report["validation"] = []
    for run in validate:
        v = samples_of([run], holdout)
        v = Samples(v.x, v.y, np.zeros(len(v.x), dtype=bool), v.sources, v.ts_s)  # every row held out
        report["validation"].append({"source": v.sources[0], "nrmse": nrmse(model.predict(v.x)[0], v.y).tolist(),
                                     "nrmse_rbd": rigid_body_nrmse(v, arm.mjcf)})
    model.save(out)
    report["crisp_us_per_call"] = _cost_us(model, s.x[0])
    report["model"] = str(out)
    report["model_sha256"] = file_sha256(out)
    report["robot_model"] = str(arm.mjcf)
    report_path = out.with_suffix(".report.json")
    report_path.write_text(json.dumps(report, indent=2), encoding="utf-8")
    report["report"] = str(report_path)
    return report
