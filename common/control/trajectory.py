"""Quintic joint-space segments: minimum-jerk moves, the blend profile of a replay start, and a linear ramp.

A quintic is the lowest-order polynomial that meets a position, velocity and acceleration at both
ends; with zero end velocities and accelerations it is the minimum-jerk move (Flash and Hogan), whose
peak speed is 1.875 |q1 - q0| / T at T / 2.
"""

from __future__ import annotations

import math

import numpy as np

from common.errors import LocalError


class Quintic:
    """The quintic from (q0, dq0, ddq0) to (q1, dq1, ddq1) over ``duration_s`` T [s]: positions [rad],
    velocities [rad/s] and accelerations [rad/s²], each shape (n); the velocities and accelerations
    default to zero (a minimum-jerk move)."""

    def __init__(self, q0: np.ndarray, q1: np.ndarray, duration_s: float, *, dq0: np.ndarray | None = None,
                 ddq0: np.ndarray | None = None, dq1: np.ndarray | None = None,
                 ddq1: np.ndarray | None = None) -> None:
        if not (duration_s > 0 and np.isfinite(duration_s)):
            raise LocalError(f"a quintic needs a duration > 0 and finite, got {duration_s} s")
        start = np.asarray(q0, dtype=float)
        if start.ndim != 1:
            raise LocalError(f"q0 must have shape (n,), got {start.shape}")
        zero = np.zeros_like(start)
        given = {"q1": q1, "dq0": dq0, "ddq0": ddq0, "dq1": dq1, "ddq1": ddq1}
        ends = {k: zero if v is None else np.asarray(v, dtype=float) for k, v in given.items()}
        for key, value in ends.items():
            if value.shape != start.shape:
                raise LocalError(f"{key} must have the shape of q0 {start.shape}, got {value.shape}")
        T = float(duration_s)
        # In normalised time s = t / T: q(s) = q0 + v0 s + a0/2 s² + c3 s³ + c4 s⁴ + c5 s⁵, where c3..c5
        # supply (h, v, a): the end position, velocity and acceleration the start terms leave unmet.
        v0, a0 = ends["dq0"] * T, ends["ddq0"] * T * T
        h = ends["q1"] - start - v0 - a0 / 2.0
        v = ends["dq1"] * T - v0 - a0
        a = ends["ddq1"] * T * T - a0
        self.coeffs = np.stack([start, v0, a0 / 2.0, 10 * h - 4 * v + a / 2, -15 * h + 7 * v - a,
                                6 * h - 3 * v + a / 2])  # shape (6, n), lowest power first
        self.duration_s = T

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q [rad], dq [rad/s], ddq [rad/s²]), each shape (n,), at ``t_s`` [s] from the start, clamped to
        [0, T]: before the start the start state, after the end the end state (its velocity included)."""
        T = self.duration_s
        s = min(max(t_s / T, 0.0), 1.0)
        c = self.coeffs
        q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        dq = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
        ddq = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]))
        return q, dq / T, ddq / (T * T)


def blend_weight(t_s: float | np.ndarray, duration_s: float
                 ) -> tuple[float | np.ndarray, float | np.ndarray, float | np.ndarray]:
    """The blend profile σ from 1 at t = 0 to 0 at t = T = ``duration_s`` [s], a quintic with zero slope and
    curvature at both ends, and its derivatives: (σ [—], dσ/dt [1/s], d²σ/dt² [1/s²]) at ``t_s`` [s],
    clamped to [0, T]; ``t_s`` may be an array (then each is one of its shape)."""
    if not (duration_s > 0 and np.isfinite(duration_s)):
        raise LocalError(f"a blend needs a duration > 0 and finite, got {duration_s} s")
    T = float(duration_s)
    s = np.clip(np.asarray(t_s, dtype=float) / T, 0.0, 1.0)
    sigma = 1.0 - s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    d_sigma = -30.0 * s**2 * (1.0 - s) ** 2 / T
    dd_sigma = -60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (T * T)
    if np.ndim(t_s) == 0:
        return float(sigma), float(d_sigma), float(dd_sigma)
    return sigma, d_sigma, dd_sigma


def blended_offset(dq0: np.ndarray, dv0: np.ndarray, t_s: float, duration_s: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """An offset blended out: ``Δq σ(t) + Δv t σ(t)`` with σ the :func:`blend_weight` profile over
    ``duration_s`` [s], and its rate, at ``t_s`` [s]: (offset [rad], its rate [rad/s]), shape of ``dq0``
    [rad] and ``dv0`` [rad/s] each. It is Δq with rate Δv at t = 0 and nothing after ``duration_s``: added to
    a target, it starts the target at a given position and velocity and leaves it to itself."""
    s, ds, _ = blend_weight(t_s, duration_s)
    return dq0 * s + dv0 * (t_s * s), dq0 * ds + dv0 * (s + t_s * ds)


class Ramp:
    """A weight in [0, 1] moving linearly to its target over ``ramp_s`` [s] (0: at once), stepped per period
    ``ts_s`` [s]: a position channel turning on or off at a mode switch."""

    def __init__(self, ts_s: float, ramp_s: float, value: float = 0.0) -> None:
        self.rate = ts_s / ramp_s if ramp_s > 0 else 1.0
        self.value = value
        self.target = value

    def step(self) -> float:
        """One period on; the weight now (exactly the target after ramp_s / ts periods: the last step
        takes what is left, so rounding cannot add a period)."""
        d = self.target - self.value
        if abs(d) <= self.rate * (1.0 + 1e-9):
            self.value = self.target
        else:
            self.value += math.copysign(self.rate, d)
        return self.value
