"""The [excitation] section: an identification run (docs/FUZZY.md). The robot node alone, in free space and
with no network, tracks a Fourier-series joint trajectory (common/control/excitation.py) with a local joint PD,
optionally pushed by a known external torque: a human's on a master device, or a test torque for a torque
observer. Without ``enabled`` a scenario runs its topology and ignores the section.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.config.fields import choice, doc, one_of, per_joint, positive
from common.errors import ConfigError

TRAJECTORIES: tuple[str, ...] = ("fourier", "hold", "step")
PUSHES: tuple[str, ...] = ("none", "step", "sine")
CONTROLS: tuple[str, ...] = ("pd", "tracker")


@dataclass(frozen=True)
class ExcitationSection:
    """The excitation trajectory, the local joint PD and the known push."""

    enabled: bool = field(default=False, metadata=doc(
        "—", "true, false", "An identification run: the robot node alone (`tdpa sim` only), no cloud, no network."))
    trajectory: str = field(default="fourier", metadata=doc(
        "—", one_of(TRAJECTORIES), '"fourier": a Fourier series per joint about the start, its coefficients '
        'drawn from scenario.seed; "hold": the start, at rest; "step": the start, then the start plus step_rad '
        "from step_at_s on (a tracker's sliding time)."))
    step_rad: tuple[float, ...] = field(default=(0.05,), metadata=doc(
        "rad", 'finite; 1 value or one per joint', 'The target\'s step (trajectory = "step").'))
    step_at_s: float = field(default=0.5, metadata=doc("s", ">= 0, finite", "When the target steps."))
    control: str = field(default="pd", metadata=doc(
        "—", one_of(CONTROLS), '"pd": the joint PD of kp and kd; "tracker": the slave\'s tracker of [teleop.tracker] '
        "(positions only: no torque is asked of it), with the observer's estimate."))
    harmonics: int = field(default=5, metadata=doc("—", ">= 1", "Harmonics of the Fourier series."))
    period_s: float = field(default=10.0, metadata=doc(
        "s", "> 0, finite", "The series' base period: one period holds every frequency it excites."))
    amplitude_rad: tuple[float, ...] = field(default=(0.5,), metadata=doc(
        "rad", "each > 0, finite; 1 value or one per joint", "The largest excursion from the start per joint."))
    max_speed_rad_s: tuple[float, ...] = field(default=(1.0,), metadata=doc(
        "rad/s", "each > 0, finite; 1 value or one per joint", "The largest target speed per joint."))
    fade_s: float = field(default=1.0, metadata=doc(
        "s", "> 0, finite", "The quintic fade-in from rest."))
    kp: tuple[float, ...] = field(default=(100.0,), metadata=doc(
        "N·m/rad", "each >= 0, finite; 1 value or one per joint", "The joint PD's stiffness."))
    kd: tuple[float, ...] = field(default=(10.0,), metadata=doc(
        "N·m·s/rad", "each >= 0, finite; 1 value or one per joint", "The joint PD's damping."))
    push: str = field(default="none", metadata=doc(
        "—", one_of(PUSHES), 'A known external torque on the arm (MuJoCo\'s qfrc_applied), logged as tau_push: '
        '"step" of push_nm from push_start_s on; "sine": push_nm sin(2π push_hz (t - push_start_s)) from then on.'))
    push_nm: tuple[float, ...] = field(default=(0.0,), metadata=doc(
        "N·m", "finite; 1 value or one per joint", "The push's amplitude per joint."))
    push_start_s: float = field(default=0.0, metadata=doc("s", ">= 0, finite", "When the push starts."))
    push_hz: float = field(default=1.0, metadata=doc("Hz", "> 0, finite", 'The sine push\'s frequency.'))

    def __post_init__(self) -> None:
        choice(self.trajectory, TRAJECTORIES, "trajectory")
        choice(self.push, PUSHES, "push")
        choice(self.control, CONTROLS, "control")
        positive(self.step_at_s, "step_at_s", allow_zero=True)
        if self.harmonics < 1:
            raise ConfigError(f"harmonics = {self.harmonics} must be >= 1")
        for key in ("period_s", "fade_s", "push_hz"):
            positive(getattr(self, key), key)
        positive(self.push_start_s, "push_start_s", allow_zero=True)
        for key, zero in (("amplitude_rad", False), ("max_speed_rad_s", False), ("kp", True), ("kd", True)):
            values = getattr(self, key)
            if not values:
                raise ConfigError(f"{key} needs 1 value or one per joint")
            for v in values:
                positive(v, key, allow_zero=zero)
        for key in ("push_nm", "step_rad"):
            values = getattr(self, key)
            if not values or not np.all(np.isfinite(values)):
                raise ConfigError(f"{key} = {list(values)} needs 1 finite value or one per joint")

    def per_joint(self, key: str, n: int) -> np.ndarray:
        """The values of ``key`` (1 or n of them) as shape (n,)."""
        return per_joint(getattr(self, key), f"excitation.{key}", n)
