"""The [teleop] section: the tele-operation topology of the second paper (docs/SHARED_CONTROL.md). An
operator station with a master device and a simulated human takes the cloud's place; the robot node is
the slave station. Without ``enabled`` a scenario runs the cloud topology and ignores the section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from common.config.build import build_plugin_tables, settle_plugin
from common.config.fields import choice, doc, one_of, per_joint, positive
from common.config.human import HumanConfig
from common.config.observer import ObserverSection
from common.control.mode import LinkLossPolicy, Mode
from common.control.nftsm import NftsmConfig
from common.control.tracker import TRACKERS
from common.errors import ConfigError

CHANNELS: tuple[str, ...] = ("wave", "raw-positions")
POSITION_CHANNELS: tuple[str, ...] = ("role", "both", "off")
REPLAY_STARTS: tuple[str, ...] = ("approach", "blend", "nearest")
REPLAY_TORQUES: tuple[str, ...] = ("none", "feedforward")
MASTER_LAWS: tuple[str, ...] = ("impedance", "nftsm")
MODES: tuple[str, ...] = tuple(m.value for m in Mode)


@dataclass(frozen=True)
class ModeSwitchSection:
    """One scripted mode request of the operator ([[teleop.switch]])."""

    t: float = field(default=0.0, metadata=doc("s", ">= 0, finite; not below the previous switch's",
                                               "When the operator asks."))
    mode: str = field(default="", metadata=doc("—", one_of(MODES), "The mode asked for; required."))

    def __post_init__(self) -> None:
        positive(self.t, "t", allow_zero=True)
        choice(self.mode, MODES, "mode")


@dataclass(frozen=True)
class TrackerSection:
    """The slave's local tracker: ``name`` picks a plugin (common/control/tracker.py). Each tracker's keys sit in a
    table of its name, [teleop.tracker.computed_torque] or [teleop.tracker.nftsm], so that one file holds them
    all and `--set teleop.tracker.name=…` switches; the picked tracker's keys may also sit in [teleop.tracker]
    itself."""

    name: str = field(default="computed_torque", metadata=doc(
        "—", "a registered tracker (the tables below)", "The slave's joint-space tracker, by name."))
    params: Any = field(default=None, metadata={"plugins": True})

    def __post_init__(self) -> None:
        settle_plugin(self, TRACKERS, "tracker")

    @classmethod
    def from_table(cls, data: Mapping[str, Any], prefix: str) -> "TrackerSection":
        return cls(*build_plugin_tables(data, prefix, TRACKERS, cls.name, "tracker"))

    @classmethod
    def plugin_tables(cls) -> list[tuple[str, str, type]]:
        """For docs/CONFIG.md: a table per registered tracker, under its name."""
        return [(name, "", plugin.config) for name, plugin in sorted(TRACKERS.items())]


@dataclass(frozen=True)
class TeleopSection:
    """Bilateral tele-operation with online switching to autonomous replay: the master, the channel, the
    slave's proxy coupling and tracker, the mode requests, the replay and the human."""

    enabled: bool = field(default=False, metadata=doc(
        "—", "true, false", "The tele-operation topology: an operator station (operator_node/) in the cloud's "
        "place, the robot node as the slave station."))
    channel: str = field(default="wave", metadata=doc(
        "—", one_of(CHANNELS), '"wave": wave variables with the PO/PC of [tdpa.wave] (tdpa.scheme must be '
        '"wave"); "raw-positions": the delayed positions and velocities with no wave and no PC, the paper\'s '
        "Fig. 3 ablation."))
    master_model: str = field(default="planar2dof_master.xml", metadata=doc(
        "—", "a bundled model name or an MJCF path", "The master device's MJCF (as robot.model); same joints as "
        "the slave."))
    master_keyframe: str = field(default="home", metadata=doc(
        "—", "any string", "The keyframe the master starts from."))
    master_damping_nms: tuple[float, ...] = field(default=(1.0,), metadata=doc(
        "N·m·s/rad", "each > 0, finite; 1 value or one per joint", "The master's local damping before a session "
        "and while the link is lost."))
    switch: tuple[ModeSwitchSection, ...] = field(default=(), metadata=doc(
        "—", "[[teleop.switch]] tables, times not decreasing", "The operator's scripted mode requests "
        "(ModeSwitchSection); `tdpa operator switch` adds requests in a real run."))
    on_link_loss: str = field(default="hold", metadata=doc(
        "—", one_of(tuple(p.value for p in LinkLossPolicy)), "What the slave does when the link is lost in "
        'autonomous mode: "hold" the replay, "continue" it, or "safe" (damp, then tele-operation).'))
    position_channel: str = field(default="role", metadata=doc(
        "—", one_of(POSITION_CHANNELS), '"role": the slave corrects its proxy toward q_m in tele-operation and '
        'the master follows q_s in autonomous mode; "both": both always; "off": neither.'))
    k_m: float = field(default=10.0, metadata=doc(
        "1/s", ">= 0, finite", "The master's position-channel gain: a spring b*k_m toward q_s(t - T2)."))
    k_s: float = field(default=10.0, metadata=doc(
        "1/s", ">= 0, finite", "The slave's position-channel gain on its proxy toward q_m(t - T1)."))
    channel_ramp_s: float = field(default=0.3, metadata=doc(
        "s", ">= 0, finite (0: at once)", "How long a position channel takes to turn on or off at a switch."))
    coupling_k: tuple[float, ...] = field(default=(300.0,), metadata=doc(
        "N·m/rad", "each >= 0, finite; 1 value or one per joint", "The virtual coupling's stiffness K_c between "
        "the proxy and the robot."))
    coupling_b: tuple[float, ...] = field(default=(10.0,), metadata=doc(
        "N·m·s/rad", "each >= 0, finite; 1 value or one per joint", "The virtual coupling's damping B_c."))
    replay_start: str = field(default="approach", metadata=doc(
        "—", one_of(REPLAY_STARTS), 'How the replay starts where the slave is: "approach": a minimum-jerk '
        'segment to the recording\'s start; "blend": the recording with the offset blended out; "nearest": '
        "from the recording's nearest sample, the rest blended out."))
    replay_approach_s: float = field(default=1.0, metadata=doc(
        "s", "> 0, finite", "The approach segment's duration."))
    replay_blend_s: float = field(default=0.5, metadata=doc(
        "s", "> 0, finite", "How long blend and nearest take to blend the offset out."))
    replay_file: str = field(default="", metadata=doc(
        "—", "empty, or a recording.npz or recording.part path", "Replay an earlier run's recording, or what a "
        "killed real run streamed (relative to the config's folder, else the working directory); empty: this "
        "run's own tele-operation."))
    replay_torque: str = field(default="none", metadata=doc(
        "—", one_of(REPLAY_TORQUES), '"feedforward": add the recorded interaction torque to the tracker\'s.'))
    replay_smooth_s: float = field(default=0.02, metadata=doc(
        "s", ">= 0, finite (0: none)", "The zero-phase moving average over the recording before the replay "
        "differentiates it."))
    tracker: TrackerSection = field(default_factory=TrackerSection, metadata=doc(
        "—", "a table", "The slave's joint-space tracker (below)."))
    human: HumanConfig = field(default_factory=HumanConfig, metadata=doc(
        "—", "a table", "The simulated human at the master (below)."))
    master_observer: ObserverSection = field(default_factory=ObserverSection, metadata=doc(
        "—", "a table", "The master's torque observer, of the human's torque (as [observer])."))
    master_law: str = field(default="impedance", metadata=doc(
        "—", one_of(MASTER_LAWS), '"impedance": the master is its wave port, and in autonomous mode the position '
        'channel\'s spring pulls it after the slave; "nftsm": in autonomous mode the paper\'s master law (56), '
        "the NFTSM of [teleop.master_nftsm] on the master's model, tracks the slave's received position in the "
        "spring's place (the port stays); in tele-operation the master is its port either way."))
    master_nftsm: NftsmConfig = field(default_factory=NftsmConfig, metadata=doc(
        "—", "a table", 'The master law\'s NFTSM (as [teleop.tracker.nftsm]; c5-c8 act, autonomous mode), when '
        'master_law = "nftsm".'))

    def __post_init__(self) -> None:
        choice(self.channel, CHANNELS, "channel")
        choice(self.position_channel, POSITION_CHANNELS, "position_channel")
        choice(self.on_link_loss, tuple(p.value for p in LinkLossPolicy), "on_link_loss")
        choice(self.replay_start, REPLAY_STARTS, "replay_start")
        choice(self.replay_torque, REPLAY_TORQUES, "replay_torque")
        choice(self.master_law, MASTER_LAWS, "master_law")
        for key in ("k_m", "k_s", "channel_ramp_s", "replay_smooth_s"):
            positive(getattr(self, key), key, allow_zero=True)
        for key in ("replay_approach_s", "replay_blend_s"):
            positive(getattr(self, key), key)
        for key, zero in (("master_damping_nms", False), ("coupling_k", True), ("coupling_b", True)):
            values = getattr(self, key)
            if not values:
                raise ConfigError(f"{key} needs 1 value or one per joint")
            for v in values:
                positive(v, key, allow_zero=zero)
        previous = 0.0
        for i, sw in enumerate(self.switch):
            if sw.t < previous:
                raise ConfigError(f"switch[{i}] (to {sw.mode} at t = {sw.t} s): times must not decrease")
            previous = sw.t

    def per_joint(self, key: str, n: int) -> np.ndarray:
        """The values of ``key`` (1 or n of them) as shape (n,)."""
        return per_joint(getattr(self, key), f"teleop.{key}", n)

