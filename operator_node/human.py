"""The simulated human: the operator's hand on the master device, an impedance about a scripted target.

Per control period the carrier calls :meth:`Human.step` with the master's joints and applies the torque it
returns; the hand's energy into the device is the ground truth the energy observers are compared with.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from common.config.fields import choice, doc, one_of, positive
from common.control.trajectory import Quintic, blend_weight
from common.errors import ConfigError, LocalError

SEGMENT_KINDS: tuple[str, ...] = ("move", "sine", "hold", "release", "grasp")
# The keys each kind takes besides t and kind; the others must keep their defaults.
_KIND_KEYS: dict[str, tuple[str, ...]] = {
    "move": ("q", "duration_s"), "sine": ("amplitude_rad", "frequency_hz", "duration_s"),
    "hold": (), "release": (), "grasp": ()}
_TREMOR_SINES = 4  # enough incommensurate sines for an irregular tremor, few enough to stay cheap at 1 kHz
_TIME_TOL_S = 1e-9  # a sum of script times may round below the time it should reach


@dataclass(frozen=True)
class ScriptSegment:
    """One segment of the human's intent, from ``t`` until the next segment starts:

    * move: the target goes to ``q`` over duration_s along a quintic (minimum-jerk from rest) that starts
      from the target's position, velocity and acceleration then, so a move may cut a running one. A push
      is a move whose target lies beyond a contact: the target holds there until the next segment;
    * sine: the target oscillates by amplitude_rad at frequency_hz about where it is, for duration_s, then
      holds where the sine ended;
    * hold: the target stops where it is;
    * release: the grip ramps to 0 over grip_ramp_s while the target runs on; released, the target tracks
      the master so nothing jumps, and the script must grasp before the next move, sine or hold;
    * grasp: the target is anchored at the master's position at that instant and the grip ramps to 1.
    """

    t: float = field(default=0.0, metadata=doc("s", ">= 0, finite; not below the previous segment's",
                                               "When the segment starts."))
    kind: str = field(default="", metadata=doc("—", one_of(SEGMENT_KINDS), "What the hand does (above); required."))
    q: tuple[float, ...] = field(default=(), metadata=doc(
        "rad", "move: one value per joint; the others: empty", "The move's target."))
    duration_s: float = field(default=0.0, metadata=doc(
        "s", "move, sine: > 0, finite; the others: 0", "How long the move or the sine lasts."))
    amplitude_rad: tuple[float, ...] = field(default=(), metadata=doc(
        "rad", "sine: finite, 1 value or one per joint; the others: empty", "The sine's amplitude."))
    frequency_hz: float = field(default=0.0, metadata=doc(
        "Hz", "sine: > 0, finite; the others: 0", "The sine's frequency."))

    def __post_init__(self) -> None:
        choice(self.kind, SEGMENT_KINDS, "kind")
        positive(self.t, "t", allow_zero=True)
        takes = _KIND_KEYS[self.kind]
        for key in ("q", "duration_s", "amplitude_rad", "frequency_hz"):
            if key not in takes and getattr(self, key) != _DEFAULTS[key]:
                raise ConfigError(f"{key}: a {self.kind} segment (t = {self.t} s) takes "
                                  f"{', '.join(takes) if takes else 'only t and kind'}")
        if "duration_s" in takes:
            positive(self.duration_s, "duration_s")
        if self.kind == "move" and not self.q:
            raise ConfigError(f"q: the move at t = {self.t} s needs a target, one value per joint [rad]")
        if self.kind == "sine":
            positive(self.frequency_hz, "frequency_hz")
            if not self.amplitude_rad or not np.all(np.isfinite(self.amplitude_rad)):
                raise ConfigError(f"amplitude_rad: the sine at t = {self.t} s needs finite amplitudes, "
                                  "1 value or one per joint [rad]")


_DEFAULTS = {f.name: f.default for f in dataclasses.fields(ScriptSegment)}


@dataclass(frozen=True)
class HumanConfig:
    """The simulated human's hand (operator_node/human.py): impedance, grip, muscle lag, saturation, tremor and
    the script of its intent."""

    k_h: tuple[float, ...] = field(default=(150.0,), metadata=doc(
        "N·m/rad", "each >= 0, finite; 1 value or one per joint", "The hand's stiffness K_h about the target."))
    b_h: tuple[float, ...] = field(default=(10.0,), metadata=doc(
        "N·m·s/rad", "each >= 0, finite; 1 value or one per joint", "The hand's damping B_h about the target's "
        "velocity."))
    grip_ramp_s: float = field(default=0.2, metadata=doc(
        "s", ">= 0, finite (0: at once)", "How long the grip takes to fall to 0 at a release and rise to 1 at a "
        "grasp."))
    lag_s: float = field(default=0.0, metadata=doc(
        "s", ">= 0, finite (0: none)", "The muscle's time constant: the torque follows the impedance's through a "
        "first-order lag."))
    max_torque_nm: float = field(default=math.inf, metadata=doc(
        "N·m", "> 0 (inf: none)", "The largest torque the hand applies on each joint."))
    tremor_nm: float = field(default=0.0, metadata=doc(
        "N·m", ">= 0, finite (0: none)", "The tremor's bound on each joint: a sum of sines in tremor_hz."))
    tremor_hz: tuple[float, ...] = field(default=(8.0, 12.0), metadata=doc(
        "Hz", "2 values, 0 < low <= high, finite", "The band of the tremor's sines (physiological: 8-12 Hz)."))
    seed: int = field(default=0, metadata=doc(
        "—", ">= 0", "Seed of the tremor's frequencies and phases."))
    script: tuple[ScriptSegment, ...] = field(default=(), metadata=doc(
        "—", "segments, times not decreasing; a release is followed by a grasp at least grip_ramp_s later "
        "before any other segment", "The human's intent (ScriptSegment); the hand starts holding the device "
        "at the master's first position."))

    def __post_init__(self) -> None:
        for key in ("k_h", "b_h"):
            values = getattr(self, key)
            if not values or any(not (v >= 0 and np.isfinite(v)) for v in values):
                raise ConfigError(f"{key} = {list(values)} must be one or more values >= 0 and finite")
        positive(self.grip_ramp_s, "grip_ramp_s", allow_zero=True)
        positive(self.lag_s, "lag_s", allow_zero=True)
        if not self.max_torque_nm > 0:
            raise ConfigError(f"max_torque_nm = {self.max_torque_nm} must be > 0 (inf: none)")
        positive(self.tremor_nm, "tremor_nm", allow_zero=True)
        if len(self.tremor_hz) != 2 or not 0 < self.tremor_hz[0] <= self.tremor_hz[1] < math.inf:
            raise ConfigError(f"tremor_hz = {list(self.tremor_hz)} must be a band [low, high], 0 < low <= high")
        if self.seed < 0:
            raise ConfigError(f"seed = {self.seed} must be >= 0")
        self._check_script()

    def _check_script(self) -> None:
        held, released_s, previous_s = True, 0.0, 0.0
        for i, seg in enumerate(self.script):
            where = f"script[{i}] ({seg.kind} at t = {seg.t} s)"
            if seg.t < previous_s:
                raise ConfigError(f"{where}: times must not decrease (the segment before starts at {previous_s} s)")
            previous_s = seg.t
            if seg.kind == "release":
                if not held:
                    raise ConfigError(f"{where}: the hand is released already; grasp first")
                held, released_s = False, seg.t
            elif seg.kind == "grasp":
                if held:
                    raise ConfigError(f"{where}: the hand holds the device already; a grasp follows a release")
                if seg.t < released_s + self.grip_ramp_s - _TIME_TOL_S:
                    raise ConfigError(f"{where}: the release at {released_s} s lasts grip_ramp_s = "
                                      f"{self.grip_ramp_s} s; grasp after it")
                held = True
            elif not held:
                raise ConfigError(f"{where}: the hand is released (at {released_s} s); grasp first")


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
