"""Excitation trajectories for identification (issue 15, begun): a Fourier series per joint, after Swevers,
Ganseman, Tukel, De Schutter and Van Brussel, faded in from rest.

Per joint i, with the base frequency ``ω = 2π / period_s`` and L harmonics,

    e_i(t) = Σ_l [a_il / (ω l) sin(ω l t) − b_il / (ω l) cos(ω l t)]

is periodic, so one period holds every frequency the identification sees. The coefficients are drawn
from a seed and scaled so that, over a period, ``|e_i − e_i(0)|`` stays within ``amplitude_rad`` and
``|ė_i|`` within ``max_speed_rad_s``. The target ``q = q0 + w(t) (e(t) − e(0))`` starts at ``q0`` at rest:
``w`` is the quintic fade from 0 to 1 over ``fade_s`` (common.control.trajectory.blend_weight, reversed).
"""

from __future__ import annotations

import math

import numpy as np

from common.control.trajectory import blend_weight
from common.errors import LocalError

_GRID = 2048  # samples per period on which the bounds are taken


class FourierExcitation:
    """The excitation of an n-joint arm about ``q0`` [rad], shape (n,): ``harmonics`` L, one period of
    ``period_s`` [s], the bounds ``amplitude_rad`` [rad] and ``max_speed_rad_s`` [rad/s] (one value or one
    per joint), faded in over ``fade_s`` [s]; coefficients from ``seed``."""

    def __init__(self, q0: np.ndarray, *, harmonics: int = 5, period_s: float = 10.0,
                 amplitude_rad: float | np.ndarray = 0.5, max_speed_rad_s: float | np.ndarray = 1.0,
                 fade_s: float = 1.0, seed: int = 0) -> None:
        q0 = np.asarray(q0, dtype=float)
        if q0.ndim != 1 or harmonics < 1 or not (period_s > 0 and fade_s > 0):
            raise LocalError(f"an excitation needs q0 of shape (n,), harmonics >= 1, period_s > 0 and fade_s > 0; "
                             f"got shape {q0.shape}, {harmonics}, {period_s}, {fade_s}")
        n = q0.shape[0]
        amp = np.broadcast_to(np.asarray(amplitude_rad, dtype=float), (n,))
        speed = np.broadcast_to(np.asarray(max_speed_rad_s, dtype=float), (n,))
        if np.any(amp <= 0) or np.any(speed <= 0):
            raise LocalError("an excitation's amplitude and speed bounds must be > 0")
        self.q0 = q0
        self.omega = 2.0 * math.pi / period_s
        self.fade_s = fade_s
        self.l = np.arange(1, harmonics + 1, dtype=float)  # (L,)
        rng = np.random.default_rng(seed)
        a, b = rng.uniform(-1.0, 1.0, (2, n, harmonics))
        # scale each joint onto its tighter bound, over one period
        t = np.linspace(0.0, period_s, _GRID, endpoint=False)
        e, de, _ = self._series(a, b, t)
        scale = np.minimum(amp / np.abs(e - e[:1]).max(axis=0), speed / np.abs(de).max(axis=0))
        self.a, self.b = a * scale[:, None], b * scale[:, None]
        self._e0 = self._series(self.a, self.b, np.zeros(1))[0][0]

    def _series(self, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """e, ė, ë at the times ``t`` (T,): each shape (T, n)."""
        wl = self.omega * self.l  # (L,)
        s, c = np.sin(np.outer(t, wl)), np.cos(np.outer(t, wl))  # (T, L)
        e = s @ (a / wl).T - c @ (b / wl).T
        de = c @ a.T + s @ b.T
        dde = -s @ (a * wl).T + c @ (b * wl).T
        return e, de, dde

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q [rad], dq [rad/s], ddq [rad/s²]), each shape (n,), at ``t_s`` [s] from the start (>= 0)."""
        e, de, dde = (x[0] for x in self._series(self.a, self.b, np.array([max(t_s, 0.0)])))
        s, ds, dds = blend_weight(t_s, self.fade_s)
        w, dw, ddw = 1.0 - s, -ds, -dds  # the fade-in, 0 -> 1
        x = e - self._e0
        return self.q0 + w * x, dw * x + w * de, ddw * x + 2.0 * dw * de + w * dde
