"""The whole scenario (:class:`Scenario`) and its sections of what is run: [scenario], [robot],
[controller] and [reference]; the [tdpa], [netem] and [[faults]] sections have their own modules.

A controller's own keys are the rest of ``[controller]`` (common/control/controller.py), built from the
live registry (``ControllerSection.from_table``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.util import find_spec
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from common.errors import ConfigError, EnvironmentFailure
from common.channel import SCHEMES as CHANNEL_SCHEMES
from common.control.controller import controllers
from common.control.dynamics import Arm
from common.physics.fuzzy_model import FuzzyModel
from common.config.build import build_plugin, plugin_tables, settle_plugin
from common.config.excitation import ExcitationSection
from common.config.faults import FaultSection
from common.config.fields import choice, doc, one_of, positive
from common.config.netem import NetemSection
from common.config.observer import ObserverSection
from common.config.tdpa import CUSTOM, VARIANTS, TdpaSection, variant_of
from common.config.teleop import TeleopSection

REFERENCE_KINDS: tuple[str, ...] = ("point", "circle")


@dataclass(frozen=True)
class ScenarioSection:
    """What is run, for how long, at which control period."""

    name: str = field(default="unnamed", metadata=doc(
        "—", "any string", "The run's name in reports and output folders; a file without one gets the file's stem."))
    description: str = field(default="", metadata=doc("—", "any string", "One line, listed by `tdpa presets`."))
    duration_s: float = field(default=10.0, metadata=doc(
        "s", "> 0, finite", "Simulated time of a lockstep run; `tdpa run` sets it to its --duration."))
    ts_s: float = field(default=0.001, metadata=doc("s", "> 0, finite", "Control period (1 kHz: 0.001)."))
    seed: int = field(default=0, metadata=doc(
        "—", "any integer", "Seed of the channel models; `--seed` overrides it."))
    evaluation_start_s: float = field(default=0.0, metadata=doc(
        "s", "[0, duration_s)", "Start of the tracking-error window (MSE), which runs from here to the end."))

    def __post_init__(self) -> None:
        positive(self.duration_s, "duration_s")
        positive(self.ts_s, "ts_s")
        if not 0.0 <= self.evaluation_start_s < self.duration_s:
            raise ConfigError(f"evaluation_start_s = {self.evaluation_start_s} must lie in [0, duration_s = "
                              f"{self.duration_s}); set scenario.evaluation_start_s for a shorter run")

    @property
    def steps(self) -> int:
        return int(round(self.duration_s / self.ts_s))


@dataclass(frozen=True)
class RobotSection:
    """The robot: its models, initial joints, limits and safe mode."""

    model: str = field(default="planar2dof.xml", metadata=doc(
        "—", "a bundled model name or an MJCF path", "The robot's MJCF, which Pinocchio loads: a name in "
        "robot_node/models or a path (relative to the config file's folder, else to the working directory)."))
    scene: str = field(default="", metadata=doc(
        "—", "empty, or as model", "An MJCF that includes the robot plus its environment, which MuJoCo loads; "
        "empty: the model."))
    site: str = field(default="tool", metadata=doc("—", "a site of the model", "The tool site's name."))
    keyframe: str = field(default="home", metadata=doc(
        "—", "any string", "The keyframe the joints start from when q0 is empty (zeros if the model has none)."))
    q0: tuple[float, ...] = field(default=(), metadata=doc(
        "rad", "empty, or one value per joint", "Initial joints; empty: from keyframe."))
    max_joint_speed_rad_s: float = field(default=20.0, metadata=doc(
        "rad/s", "> 0, finite", "A run whose joint speed norm |dq_r| exceeds this is declared diverged."))
    rate_limit_nm_s: float = field(default=0.0, metadata=doc(
        "N·m/s", ">= 0, finite (0: none)", "Torque-rate limit of the commanded torque."))
    velocity_limits_rad_s: tuple[float, ...] = field(default=(), metadata=doc(
        "rad/s", "empty, or one value > 0, finite per joint", "Joint speed limits, counted when exceeded; "
        "empty: not checked."))
    safe_damping_nms: tuple[float, ...] = field(default=(5.0,), metadata=doc(
        "N·m·s/rad", "each > 0, finite; 1 value or one per joint", "The local joint damping applied before a "
        "session and in safe mode (one value broadcasts)."))
    safe_after_cycles: int = field(default=20, metadata=doc(
        "cycles", ">= 1", "Cycles without a fresh command before safe mode (libfranka stops after 20)."))

    def __post_init__(self) -> None:
        positive(self.max_joint_speed_rad_s, "max_joint_speed_rad_s")
        for v in self.safe_damping_nms:
            positive(v, "safe_damping_nms")
        if self.safe_after_cycles < 1:
            raise ConfigError(f"safe_after_cycles = {self.safe_after_cycles} must be >= 1")
        positive(self.rate_limit_nm_s, "rate_limit_nm_s", allow_zero=True)
        for v in self.velocity_limits_rad_s:
            positive(v, "velocity_limits_rad_s")


@dataclass(frozen=True)
class ControllerSection:
    """The cloud's controller: ``name`` picks a plugin (common/control/controller.py; the bundled ones are in
    cloud_node/controllers/), and the other keys of [controller] are that controller's own (a table each, below)."""

    name: str = field(default="cartesian_pd", metadata=doc(
        "—", "a registered controller (the tables below)", "The controller, by name."))
    params: Any = field(default=None, metadata={"plugins": True})  # its config dataclass; None: the defaults

    def __post_init__(self) -> None:
        settle_plugin(self, controllers(), "controller")

    @classmethod
    def from_table(cls, data: Mapping[str, Any], prefix: str) -> "ControllerSection":
        """[controller]: ``name``, then the named controller's own keys, built by its config dataclass."""
        return cls(*build_plugin(data, prefix, controllers(), cls.name, "controller"))

    @classmethod
    def plugin_tables(cls) -> list[tuple[str, str, type]]:
        """For docs/CONFIG.md: a table per registered controller, by name."""
        return plugin_tables(controllers())


@dataclass(frozen=True)
class ReferenceSection:
    """The tool's reference: a point to regulate to, or a circle (center to depth_m: kind "circle" only)."""

    kind: str = field(default="point", metadata=doc(
        "—", one_of(REFERENCE_KINDS), '"point": regulation to point; "circle": a circle in the horizontal plane '
        "through center."))
    point: tuple[float, ...] = field(default=(0.5, 0.0, 0.5), metadata=doc("m", "3 values", "The point (x, y, z)."))
    center: tuple[float, ...] = field(default=(0.5, 0.0, 0.21), metadata=doc(
        "m", "3 values", "The circle's center (x, y, z)."))
    radius_m: float = field(default=0.1, metadata=doc(
        "m", ">= 0, finite", "The circle's radius; it runs counter-clockwise from center + (radius, 0, 0)."))
    period_s: float = field(default=5.0, metadata=doc("s", "> 0, finite", "Time of one lap."))
    depth_m: float = field(default=0.0, metadata=doc(
        "m", "any number", "The commanded depth below the circle's plane (into a table)."))

    def __post_init__(self) -> None:
        choice(self.kind, REFERENCE_KINDS, "kind")
        for key in ("point", "center"):
            if len(getattr(self, key)) != 3:
                raise ConfigError(f"{key} needs 3 values [m], got {len(getattr(self, key))}")
        positive(self.radius_m, "radius_m", allow_zero=True)
        positive(self.period_s, "period_s")


@dataclass(frozen=True)
class Scenario:
    """A whole scenario. ``source`` is the file it came from (None for built ones); ``variant`` is not
    passed but derived from ``tdpa`` (:func:`variant_of`), so every summary names what actually ran."""

    scenario: ScenarioSection = field(default_factory=ScenarioSection)
    robot: RobotSection = field(default_factory=RobotSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    reference: ReferenceSection = field(default_factory=ReferenceSection)
    tdpa: TdpaSection = field(default_factory=TdpaSection)
    netem: NetemSection = field(default_factory=NetemSection)
    faults: tuple[FaultSection, ...] = ()
    teleop: TeleopSection = field(default_factory=TeleopSection)
    excitation: ExcitationSection = field(default_factory=ExcitationSection)
    observer: ObserverSection = field(default_factory=ObserverSection)
    variant: str = field(default="modified", init=False, metadata=doc(
        "—", one_of(VARIANTS), "Named [tdpa] switches (table below) that fill the ones the file's [tdpa] "
        "leaves out; `--variant` sets them over the file's instead. A run reports the variant its switches "
        f'match, else "{CUSTOM}".'))
    source: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "variant", variant_of(self.tdpa))  # frozen: the one write, at construction
        plugin = controllers()[self.controller.name]
        missing = [c for c in CHANNEL_SCHEMES[self.tdpa.scheme].requires if c not in plugin.provides]
        if missing:
            raise ConfigError(f"tdpa.scheme = '{self.tdpa.scheme}' needs the controller's {', '.join(missing)}, "
                              f"which controller '{plugin.name}' does not provide")
        if self.teleop.enabled and self.excitation.enabled:
            raise ConfigError("teleop.enabled and excitation.enabled: a scenario runs one of them")
        if self.teleop.enabled and self.teleop.channel == "wave" and self.tdpa.scheme != "wave":
            raise ConfigError(f"teleop.channel = 'wave' needs tdpa.scheme = 'wave', got '{self.tdpa.scheme}'")
        if self.tdpa.drift_compensation:
            # Schur check without the model: a full matrix is checked here, a diagonal per entry.
            k = np.asarray(self.tdpa.k_pos, dtype=float)
            self.tdpa.check_schur(self.scenario.ts_s, k.shape[0] if k.ndim == 2 else k.size)

    def model_path(self) -> Path:
        """The robot's MJCF (``robot.model``), for Pinocchio: a path (relative to the config's folder) or a bundled name."""
        return self._find_model(self.robot.model, "robot.model")

    def master_path(self) -> Path:
        """The master device's MJCF (``teleop.master_model``), which the operator's MuJoCo loads."""
        return self._find_model(self.teleop.master_model, "teleop.master_model")

    def replay_path(self) -> Path | None:
        """``teleop.replay_file`` (relative to the config's folder, else the working directory), or None."""
        name = self.teleop.replay_file
        # a recording.npz, or a real run's recording.part folder
        return self._resolve(name, "teleop.replay_file", folders=True) if name else None

    def observer_arm(self, master: bool = False) -> Arm:
        """The arm the robot's (or, with ``master``, the master's) observer runs on: its MJCF and its fuzzy model
        file, if the observer names one (relative to the config's folder, else the working directory)."""
        section = self.teleop.master_observer if master else self.observer
        mjcf = self.master_path() if master else self.model_path()
        name = getattr(section.params, "fuzzy_model", "")
        key = f"{'teleop.master_observer' if master else 'observer'}.fuzzy_model"
        return Arm(mjcf, self._resolve(name, key) if name else None)

    def build_tracker(self, model: Any) -> Any:
        """The slave's tracker of [teleop.tracker] (common.control.tracker.Tracker) for the robot's dynamic model
        (common.physics.pinocchio_model.PinocchioModel), its arm, period and joint speed limits."""
        from common.control.tracker import TRACKERS, TrackerContext

        r, n = self.robot, model.n
        limits = np.asarray(r.velocity_limits_rad_s, dtype=float) if r.velocity_limits_rad_s else np.full(n, np.inf)
        context = TrackerContext(model, self.tracker_arm(), self.scenario.ts_s, limits)
        return TRACKERS[self.teleop.tracker.name].build(self.teleop.tracker.params, context)

    def tracker_arm(self, master: bool = False) -> Arm:
        """The arm the slave's tracker (with ``master``, the master law's NFTSM) runs on: its MJCF and the
        tracker's fuzzy model file, if it names one."""
        if master:
            name, mjcf, key = self.teleop.master_nftsm.fuzzy_model, self.master_path(), "teleop.master_nftsm"
        else:
            name, mjcf = getattr(self.teleop.tracker.params, "fuzzy_model", ""), self.model_path()
            key = "teleop.tracker"
        return Arm(mjcf, self._resolve(name, f"{key}.fuzzy_model") if name else None)

    def build_master_tracker(self, model: Any) -> Any:
        """The master law's NFTSM ([teleop.master_nftsm]) for the master's dynamic model
        (common.physics.pinocchio_model.PinocchioModel)."""
        from common.control.tracker import TRACKERS, TrackerContext

        context = TrackerContext(model, self.tracker_arm(master=True), self.scenario.ts_s, np.full(model.n, np.inf))
        return TRACKERS["nftsm"].build(self.teleop.master_nftsm, context)

    def check_models(self) -> None:
        """A ConfigError now, not at 1 kHz: an observer's or the tracker's fuzzy model is another arm's (or no model
        at all), or the tracker tracks torques the scenario has no observer to estimate."""
        arms = [self.observer_arm()]
        if self.teleop.enabled:
            arms.append(self.observer_arm(master=True))
        if self.teleop.enabled or self.excitation.control == "tracker":
            arms.append(self.tracker_arm())
        if self.teleop.enabled and self.teleop.master_law == "nftsm":
            arms.append(self.tracker_arm(master=True))
        if self.teleop.enabled:
            ppc = getattr(self.teleop.tracker.params, "ppc", None)
            if ppc is not None and ppc.enabled and self.observer.name == "none":
                raise ConfigError(f'teleop.tracker "{self.teleop.tracker.name}" tracks torques with the observer\'s '
                                  'estimate: set observer.name = "disturbance", or teleop.tracker.ppc.enabled = false')
            if ppc is not None and ppc.enabled and self.teleop.replay_torque == "feedforward":
                raise ConfigError(f'teleop.tracker "{self.teleop.tracker.name}" tracks the recorded torque itself; fed '
                                  'forward too, it would be applied twice: set teleop.replay_torque = "none"')
        for arm in arms:
            if arm.fuzzy is not None:
                FuzzyModel.load(arm.fuzzy, joints=arm.joints(), arm=arm.digest())

    def _resolve(self, name: str, key: str, *, folders: bool = False) -> Path:
        """The file (or, with ``folders``, the folder) ``name`` of the config key ``key``: a path, relative to the
        config file's folder, else to the working directory."""
        given = Path(name).expanduser()
        candidates = [given] if given.is_absolute() else [
            *([Path(self.source).parent / given] if self.source else []), Path.cwd() / given]
        for c in candidates:
            if c.is_file() or (folders and c.is_dir()):
                return c.resolve()
        raise ConfigError(f"{key} = '{name}' not found")

    def scene_path(self) -> Path:
        """The MJCF that MuJoCo loads: ``robot.scene``, or the model when empty."""
        return self._find_model(self.robot.scene, "robot.scene") if self.robot.scene else self.model_path()

    def _find_model(self, name: str, key: str) -> Path:
        candidates = []
        given = Path(name).expanduser()
        if given.is_absolute():
            candidates.append(given)
        else:
            if self.source:
                candidates.append(Path(self.source).parent / given)
            candidates.append(Path.cwd() / given)
            candidates.append(bundled_models_dir() / given)
        for c in candidates:
            if c.is_file():
                return c.resolve()
        names = sorted(p.name for p in bundled_models_dir().glob("*.xml"))
        raise ConfigError(f"{key} = '{name}' not found; bundled models: {', '.join(names)}")


def bundled_models_dir() -> Path:
    """robot_node/models, located without importing any node code."""
    spec = find_spec("robot_node")
    if spec is None or not spec.submodule_search_locations:
        raise EnvironmentFailure("the robot_node package is not installed; cannot find bundled models")
    return Path(next(iter(spec.submodule_search_locations))) / "models"
