"""The simulated human: the operator's hand on the master device, an impedance about a scripted target.

Per control period the carrier calls :meth:`Human.step` with the master's joints and applies the torque it
returns; the hand's energy into the device is the ground truth the energy observers are compared with.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from common.config.human import HumanConfig, ScriptSegment
from common.control.trajectory import Quintic, blend_weight
from common.errors import ConfigError, LocalError

_TREMOR_SINES = 4  # enough incommensurate sines for an irregular tremor, few enough to stay cheap at 1 kHz


class _Motion(Protocol):
    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q [rad], dq [rad/s], ddq [rad/s²]), each shape (n,), at ``t_s`` [s] from the motion's start."""
        ...


class _Hold:
    """The target standing at ``q`` [rad], shape (n,)."""

    def __init__(self, q: np.ndarray) -> None:
        self.q = q
        self._zero = np.zeros_like(q)

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.q, self._zero, self._zero


class _Sine:
    """The target at ``center + amplitude sin(2π f t)`` [rad], shape (n,), for ``duration_s`` [s], then standing
    where it ended."""

    def __init__(self, center: np.ndarray, amplitude: np.ndarray, frequency_hz: float, duration_s: float) -> None:
        self.center = center
        self.amplitude = amplitude
        self.omega = 2.0 * math.pi * frequency_hz
        self.duration_s = duration_s
        self._end = _Hold(center + amplitude * math.sin(self.omega * duration_s))

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if t_s >= self.duration_s:
            return self._end.at(t_s)
        phase = self.omega * max(t_s, 0.0)
        s, c = math.sin(phase), math.cos(phase)
        a = self.amplitude
        return self.center + a * s, a * (self.omega * c), a * (-self.omega**2 * s)


class Human:
    """The hand on an n-joint master, stepped once per control period ``ts`` [s]:
    ``tau_h = clip(g(t) (lag(K_h (q_target - q_m) + B_h (dq_target - dq_m)) + tremor(t)), ±max_torque_nm)``
    [N·m], shape (n,), with ``g`` the grip in [0, 1], ``lag`` the muscle's first-order lag (lag_s) and the
    tremor a seeded sum of sines in tremor_hz bounded by tremor_nm. The grip scales the tremor too: an open
    hand applies nothing. ``energy_J`` [J] sums ``ts tau_h · dq_m``, the energy the hand put into the device.
    """

    def __init__(self, cfg: HumanConfig, n: int, ts: float) -> None:
        if n < 1:
            raise LocalError(f"the hand needs n >= 1 joints, got {n}")
        if not (ts > 0 and np.isfinite(ts)):
            raise LocalError(f"the control period ts must be > 0 and finite, got {ts} s")
        self.cfg = cfg
        self.ts = ts
        self.k_h = _per_joint(cfg.k_h, n, "k_h")
        self.b_h = _per_joint(cfg.b_h, n, "b_h")
        for i, seg in enumerate(cfg.script):
            if seg.kind == "move" and len(seg.q) != n:
                raise ConfigError(f"script[{i}] (move at t = {seg.t} s): q has {len(seg.q)} values, "
                                  f"need one per joint ({n})")
            if seg.kind == "sine":
                _per_joint(seg.amplitude_rad, n, f"script[{i}] (sine at t = {seg.t} s): amplitude_rad")
        # exact for a command held over each period: the response to a step is 1 - e^(-t / lag_s) at every sample
        self._lag_gain = 1.0 - math.exp(-ts / cfg.lag_s) if cfg.lag_s > 0 else None
        rng = np.random.default_rng(cfg.seed)
        self._tremor_hz = rng.uniform(cfg.tremor_hz[0], cfg.tremor_hz[1], (n, _TREMOR_SINES))
        self._tremor_phase = rng.uniform(0.0, 2.0 * math.pi, (n, _TREMOR_SINES))
        self.q_target = np.zeros(n)  # [rad], shape (n,); set at the first step
        self.dq_target = np.zeros(n)  # [rad/s], shape (n,)
        self.grip = 1.0  # the hand starts holding the device
        self.energy_J = 0.0
        self._muscle = np.zeros(n)  # the lag's state [N·m]
        self._motion: _Motion = _Hold(np.zeros(n))  # anchored at the master at the first step
        self._motion_t0 = 0.0
        self._ramp = (0.0, 1.0, 1.0)  # the grip's (start [s], from, to)
        self._released_at: float | None = None  # when an open hand starts tracking the master [s]
        self._next = 0  # the script's next segment
        self._t_s = -math.inf

    def step(self, t_s: float, q_m: np.ndarray, dq_m: np.ndarray) -> np.ndarray:
        """The hand's torque tau_h [N·m], shape (n,), at ``t_s`` [s] on the master at q_m [rad], dq_m [rad/s],
        each shape (n,); once per period ts, with ``t_s`` never decreasing."""
        if t_s < self._t_s:
            raise LocalError(f"t_s = {t_s} s is before the last step's {self._t_s} s")
        if self._t_s == -math.inf:
            self._motion, self._motion_t0 = _Hold(np.array(q_m, dtype=float)), t_s
        self._t_s = t_s
        script = self.cfg.script
        while self._next < len(script) and script[self._next].t <= t_s:
            self._start(script[self._next], q_m)
            self._next += 1
        if self._released_at is not None and t_s >= self._released_at:
            self.q_target, self.dq_target = np.array(q_m, dtype=float), np.array(dq_m, dtype=float)
        else:
            self.q_target, self.dq_target, _ = self._motion.at(t_s - self._motion_t0)
        self.grip = self._grip_at(t_s)
        command = self.k_h * (self.q_target - q_m) + self.b_h * (self.dq_target - dq_m)
        if self._lag_gain is None:
            muscle = command
        else:  # strictly proper: the torque at t_s answers the commands before it only
            muscle = self._muscle
            self._muscle = muscle + self._lag_gain * (command - muscle)
        tau = np.clip(self.grip * (muscle + self.tremor(t_s)), -self.cfg.max_torque_nm, self.cfg.max_torque_nm)
        self.energy_J += self.ts * float(tau @ dq_m)
        return tau

    @property
    def holding(self) -> bool:
        """Whether the hand holds the device (a grip ramping down still holds it)."""
        return self._ramp[2] > 0.0

    def release(self, t_s: float) -> None:
        """Let go at ``t_s`` [s], as the mode protocol asks when the operator hands over to autonomous
        mode: the script's release; nothing if the hand has let go already. Script segments then act
        only once the hand grasps again."""
        if self.holding:
            self._start(ScriptSegment(t=t_s, kind="release"), np.zeros(0))

    def grasp(self, t_s: float, q_m: np.ndarray) -> None:
        """Take the device again at ``t_s`` [s] where it is, at q_m [rad], shape (n,): the script's grasp,
        as the mode protocol asks when tele-operation is back; nothing if the hand holds it."""
        if not self.holding:
            self._start(ScriptSegment(t=t_s, kind="grasp"), q_m)

    def tremor(self, t_s: float) -> np.ndarray:
        """The tremor [N·m], shape (n,), at ``t_s`` [s]: each joint's sines share tremor_nm, so it stays within it."""
        sines = np.sin(2.0 * math.pi * self._tremor_hz * t_s + self._tremor_phase)
        return (self.cfg.tremor_nm / _TREMOR_SINES) * sines.sum(axis=1)

    def _grip_at(self, t_s: float) -> float:
        start_s, g_from, g_to = self._ramp
        if self.cfg.grip_ramp_s == 0:
            return g_to
        return g_to + (g_from - g_to) * float(blend_weight(t_s - start_s, self.cfg.grip_ramp_s)[0])

    def _start(self, seg: ScriptSegment, q_m: np.ndarray) -> None:
        """Start ``seg`` at its own time (not the step's), so the script's timing does not depend on ts."""
        if seg.kind == "release":
            self._ramp = (seg.t, self._grip_at(seg.t), 0.0)
            self._released_at = seg.t + self.cfg.grip_ramp_s
            return
        if seg.kind == "grasp":
            self._ramp = (seg.t, self._grip_at(seg.t), 1.0)
            self._released_at = None
            self._motion, self._motion_t0 = _Hold(np.array(q_m, dtype=float)), seg.t
            return
        q, dq, ddq = self._motion.at(seg.t - self._motion_t0)
        if seg.kind == "move":
            self._motion = Quintic(q, np.asarray(seg.q, dtype=float), seg.duration_s, dq0=dq, ddq0=ddq)
        elif seg.kind == "sine":
            amplitude = _per_joint(seg.amplitude_rad, q.shape[0], "amplitude_rad")
            self._motion = _Sine(q, amplitude, seg.frequency_hz, seg.duration_s)
        else:
            self._motion = _Hold(q)
        self._motion_t0 = seg.t


def _per_joint(values: tuple[float, ...], n: int, key: str) -> np.ndarray:
    """``values``, 1 or n of them, as shape (n,)."""
    if len(values) not in (1, n):
        raise ConfigError(f"{key} needs 1 value or one per joint ({n}), got {len(values)}")
    return np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy()
