"""The simulated human's configuration ([teleop.human]): the hand's impedance, grip, muscle lag, saturation
and tremor, and the script of its intent (operator_node/human.py steps it)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from common.config.fields import choice, doc, one_of, positive
from common.errors import ConfigError

SEGMENT_KINDS: tuple[str, ...] = ("move", "sine", "hold", "release", "grasp")
# The keys each kind takes besides t and kind; the others must keep their defaults.
_KIND_KEYS: dict[str, tuple[str, ...]] = {
    "move": ("q", "duration_s"), "sine": ("amplitude_rad", "frequency_hz", "duration_s"),
    "hold": (), "release": (), "grasp": ()}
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
