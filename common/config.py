"""Typed scenario configuration, loaded from TOML files (bundled presets live in ``configs/``).

Every section is a frozen dataclass validated at construction. Unknown keys are rejected with a
close-match suggestion, bad values with the valid choices. All of it raises :class:`ConfigError`.

Layering: file -> variant (``no-tdpa`` | ``baseline`` | ``modified``) -> ``--set KEY=VALUE`` overrides.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from importlib.util import find_spec
from pathlib import Path
import tomllib
import types
import typing
from typing import Any, Mapping

import numpy as np

from common.errors import ConfigError
from common.passivity_port import SCHEMES as PORT_SCHEMES

VARIANTS: tuple[str, ...] = ("no-tdpa", "baseline", "modified")
# What each variant sets in [tdpa]: the published framework before the paper is "baseline".
VARIANT_SETTINGS: dict[str, dict[str, bool]] = {
    "no-tdpa": {"enabled": False, "drift_compensation": False, "shortage": False},
    "baseline": {"enabled": True, "drift_compensation": False, "shortage": False},
    "modified": {"enabled": True, "drift_compensation": True, "shortage": True},
}
SCHEMES: tuple[str, ...] = tuple(PORT_SCHEMES)
CONTROLLERS: tuple[str, ...] = ("cartesian_pd", "cartesian_impedance")  # = cloud_node.controllers.REGISTRY (tested)
DRIFT_METHODS: tuple[str, ...] = ("velocity", "position")
DISTRIBUTIONS: tuple[str, ...] = ("uniform", "normal", "pareto", "paretonormal", "gamma")
ORDERS: tuple[str, ...] = ("keep", "reorder")
LOSS_MODELS: tuple[str, ...] = ("random", "gemodel", "state")
LINK_SCHEDULES: tuple[str, ...] = ("sharp", "sine")
REFERENCE_KINDS: tuple[str, ...] = ("point", "circle")
AXES = "xyz"


def _choice(value: str, choices: tuple[str, ...], key: str) -> None:
    if value not in choices:
        hint = difflib.get_close_matches(value, choices, n=1)
        extra = f" (did you mean '{hint[0]}'?)" if hint else ""
        raise ConfigError(f"{key} = '{value}' is not valid{extra}; choose one of: {', '.join(choices)}")


def _positive(value: float, key: str, *, allow_zero: bool = False) -> None:
    if not (value >= 0 if allow_zero else value > 0) or not np.isfinite(value):
        raise ConfigError(f"{key} = {value} must be {'>= 0' if allow_zero else '> 0'} and finite")


@dataclass(frozen=True)
class ScenarioSection:
    """name; duration_s [s] simulated; ts_s [s] control period; seed for the channel models;
    evaluation_start_s [s]: the tracking-error window (MSE) runs from here to the end."""

    name: str = "unnamed"
    description: str = ""
    duration_s: float = 10.0
    ts_s: float = 0.001
    seed: int = 0
    evaluation_start_s: float = 0.0

    def __post_init__(self) -> None:
        _positive(self.duration_s, "duration_s")
        _positive(self.ts_s, "ts_s")
        if not 0.0 <= self.evaluation_start_s < self.duration_s:
            raise ConfigError(f"evaluation_start_s = {self.evaluation_start_s} must lie in [0, duration_s = "
                              f"{self.duration_s}); set scenario.evaluation_start_s for a shorter run")

    @property
    def steps(self) -> int:
        return int(round(self.duration_s / self.ts_s))


@dataclass(frozen=True)
class RobotSection:
    """model: the robot's MJCF (a bundled name in robot_node/models or a path), which Pinocchio loads;
    scene: an MJCF that includes the robot plus its environment, which MuJoCo loads (empty = model);
    site: tool site name; q0 [rad]: initial joints (empty = keyframe ``keyframe`` or zeros);
    max_joint_speed_rad_s [rad/s]: a run whose joint speed norm |dq_r| exceeds this is declared diverged;
    rate_limit_nm_s [N·m/s]: torque-rate limit of the commanded torque (0 = none);
    velocity_limits_rad_s [rad/s]: per joint, counted when exceeded (empty = not checked);
    safe_damping_nms [N·m·s/rad]: the local joint damping applied before a session and in safe mode
    (one value broadcasts); safe_after_cycles: cycles without a fresh command before safe mode
    (libfranka stops after 20)."""

    model: str = "planar2dof.xml"
    scene: str = ""
    site: str = "tool"
    keyframe: str = "home"
    q0: tuple[float, ...] = ()
    max_joint_speed_rad_s: float = 20.0
    rate_limit_nm_s: float = 0.0
    velocity_limits_rad_s: tuple[float, ...] = ()
    safe_damping_nms: tuple[float, ...] = (5.0,)
    safe_after_cycles: int = 20

    def __post_init__(self) -> None:
        _positive(self.max_joint_speed_rad_s, "max_joint_speed_rad_s")
        for v in self.safe_damping_nms:
            _positive(v, "safe_damping_nms")
        if self.safe_after_cycles < 1:
            raise ConfigError(f"safe_after_cycles = {self.safe_after_cycles} must be >= 1")
        _positive(self.rate_limit_nm_s, "rate_limit_nm_s", allow_zero=True)
        for v in self.velocity_limits_rad_s:
            _positive(v, "velocity_limits_rad_s")


@dataclass(frozen=True)
class ControllerSection:
    """name: controller by name; axes: task axes of the tool position, e.g. "xyz" or "xz";
    kp [N/m] and kd [N·s/m] per task axis (one value broadcasts).
    cartesian_impedance only (6-D task, ``axes`` must be "xyz"): ko [N·m/rad], do [N·m·s/rad] isotropic
    orientation stiffness and damping; kn [N·m/rad], dn [N·m·s/rad] null-space posture stiffness and
    damping; tank_init_J, tank_max_J [J]: the energy tank that keeps the posture stiffness passive."""

    name: str = "cartesian_pd"
    axes: str = "xyz"
    kp: tuple[float, ...] = (500.0,)
    kd: tuple[float, ...] = (40.0,)
    ko: float = 50.0
    do: float = 5.0
    kn: float = 10.0
    dn: float = 2.0
    tank_init_J: float = 0.5
    tank_max_J: float = 1.0

    def __post_init__(self) -> None:
        _choice(self.name, CONTROLLERS, "name")
        if not self.axes or any(a not in AXES for a in self.axes) or len(set(self.axes)) != len(self.axes):
            raise ConfigError(f"axes = '{self.axes}' must be distinct letters from 'xyz'")
        for key in ("kp", "kd"):
            gains = getattr(self, key)
            if len(gains) not in (1, len(self.axes)):
                raise ConfigError(f"{key} needs 1 or {len(self.axes)} values, got {len(gains)}")
            for g in gains:
                _positive(g, f"{key}")
        for key in ("ko", "do", "kn", "dn", "tank_init_J", "tank_max_J"):
            _positive(getattr(self, key), key, allow_zero=True)
        if self.tank_init_J > self.tank_max_J:
            raise ConfigError(f"tank_init_J = {self.tank_init_J} exceeds tank_max_J = {self.tank_max_J}")
        if self.name == "cartesian_impedance" and self.axes != "xyz":
            raise ConfigError(f"axes = '{self.axes}': cartesian_impedance needs the full task, 'xyz'")

    def gain(self, key: str) -> np.ndarray:
        """kp or kd as a vector over the task axes, shape (len(axes),)."""
        return np.broadcast_to(np.asarray(getattr(self, key), dtype=float), (len(self.axes),)).copy()


@dataclass(frozen=True)
class ReferenceSection:
    """kind "point": regulation to ``point`` [m], shape (3,).
    kind "circle": in the horizontal plane through ``center`` [m], shape (3,), radius_m [m], period_s [s],
    counter-clockwise from center + (radius, 0, 0), commanded depth_m [m] below the plane (into a table)."""

    kind: str = "point"
    point: tuple[float, ...] = (0.5, 0.0, 0.5)
    center: tuple[float, ...] = (0.5, 0.0, 0.21)
    radius_m: float = 0.1
    period_s: float = 5.0
    depth_m: float = 0.0

    def __post_init__(self) -> None:
        _choice(self.kind, REFERENCE_KINDS, "kind")
        for key in ("point", "center"):
            if len(getattr(self, key)) != 3:
                raise ConfigError(f"{key} needs 3 values [m], got {len(getattr(self, key))}")
        _positive(self.radius_m, "radius_m", allow_zero=True)
        _positive(self.period_s, "period_s")


@dataclass(frozen=True)
class TdpaSection:
    """Channel passivation.

    scheme: by name: "energy" (the first paper's TDPA) or "wave" (wave variables with the wave-domain
    PO/PC of the second paper, common/wave_port.py). enabled: PO/PC active (false: observe only).
    drift_compensation (eq. 20) with method "velocity" (eq. 21) or "position" (q_c - q_rd); in the wave
    scheme, the position channel: the transmitted q_r corrects the incoming wave before the observer;
    k_pos [1/s]: drift gain, a scalar, a diagonal (n,) or a full (n, n) matrix; I - ts*K_pos must be Schur.
    shortage: passivity-shortage augmentation (eq. 24) with share eta in [0, 1] (energy scheme only).
    epsilon: gate on |v|^2 or |f|^2 below which the PC does not divide.
    robot_w_max_J [J]: the most energy the robot's port may hold for release (its W1; energy scheme);
    a surplus is cut (common/passivity_port.py), so no burst of late packets releases more at once;
    inf: no bound.
    wave_b [N·m·s/rad]: the wave impedance b, a scalar or one per joint (wave scheme).
    delay_rate_bound: Remark 1's d̄ in [0, 1): a static gain sqrt(1 - d̄) on incoming waves (wave scheme).
    """

    scheme: str = "energy"
    enabled: bool = True
    drift_compensation: bool = True
    drift: str = "velocity"
    k_pos: tuple[Any, ...] = (5.0,)
    shortage: bool = True
    eta: float = 0.6
    epsilon: float = 1e-14
    robot_w_max_J: float = 1.0
    wave_b: tuple[float, ...] = (5.0,)
    delay_rate_bound: float = 0.0

    def __post_init__(self) -> None:
        _choice(self.scheme, SCHEMES, "scheme")
        if not self.wave_b or any(not b > 0 for b in self.wave_b):
            raise ConfigError(f"wave_b = {list(self.wave_b)} must be one or more values > 0 [N·m·s/rad]")
        if not 0.0 <= self.delay_rate_bound < 1.0:
            raise ConfigError(f"delay_rate_bound = {self.delay_rate_bound} must lie in [0, 1) (Remark 1)")
        _choice(self.drift, DRIFT_METHODS, "drift")
        if not 0.0 <= self.eta <= 1.0:
            raise ConfigError(f"eta = {self.eta} must lie in [0, 1] (paper eq. 25)")
        _positive(self.epsilon, "epsilon", allow_zero=True)
        if not self.robot_w_max_J > 0:
            raise ConfigError(f"robot_w_max_J = {self.robot_w_max_J} must be > 0 [J] (inf: no bound)")
        rows = [r if isinstance(r, tuple) else None for r in self.k_pos]
        if any(r is not None for r in rows) and (any(r is None for r in rows) or any(len(r) != len(rows) for r in rows)):
            raise ConfigError("k_pos must be a scalar, a list (diagonal) or a square list of lists")

    def wave_impedance(self, n: int) -> np.ndarray:
        """b [N·m·s/rad], shape (n,)."""
        if len(self.wave_b) not in (1, n):
            raise ConfigError(f"tdpa.wave_b needs 1 or {n} values, got {len(self.wave_b)}")
        return np.broadcast_to(np.asarray(self.wave_b, dtype=float), (n,)).copy()

    def k_pos_matrix(self, n: int) -> np.ndarray:
        """K_pos as an (n, n) matrix [1/s]."""
        k = np.asarray(self.k_pos, dtype=float)
        if k.ndim == 2:
            if k.shape != (n, n):
                raise ConfigError(f"tdpa.k_pos is {k.shape[0]}x{k.shape[1]}, the robot has {n} joints")
            return k
        if k.size not in (1, n):
            raise ConfigError(f"tdpa.k_pos needs 1 or {n} values, got {k.size}")
        return np.diag(np.broadcast_to(k, (n,)))

    def check_schur(self, ts_s: float, n: int) -> None:
        """Raise ConfigError unless I - ts*K_pos has spectral radius < 1 (eq. 21)."""
        if not self.drift_compensation:
            return
        a = np.eye(n) - ts_s * self.k_pos_matrix(n)
        radius = float(np.max(np.abs(np.linalg.eigvals(a))))
        if not radius < 1.0:
            raise ConfigError(
                f"tdpa.k_pos: I - ts*K_pos is not Schur (spectral radius {radius:.6g} >= 1); "
                f"for a diagonal K_pos choose 0 < k < 2/ts = {2 / ts_s:g} 1/s")


@dataclass(frozen=True)
class LinkSection:
    """One direction of the emulated network: delay_ms [ms], jitter_ms [ms] with a distribution
    ("uniform": ±jitter; the others: sigma = jitter, see netem/delay.py), loss_pct [%] random loss;
    order "keep": packets leave in order (netem with a pfifo child, the default), "reorder": jitter
    may reorder them (netem's own tfifo).
    The rest of netem's settings, with the meanings of netem/spec.py: delay_corr_pct;
    loss_model "random" (loss_pct, loss_corr_pct), "gemodel" or "state" with loss_args [%];
    duplicate_pct/duplicate_corr_pct, reorder_pct/reorder_corr_pct/reorder_gap, corrupt_pct/
    corrupt_corr_pct; rate_bps [bit/s] (0 = unlimited) with overhead_bytes; schedule "" | "sharp" |
    "sine" with schedule_mean_ms, schedule_amplitude_ms, schedule_period_s.
    spec: the same in tc-netem words; when given, it replaces every field above.
    trace_csv: a ``time_s, delay_ms[, lost]`` trace replayed as the base delay (a path relative to the
    config file), wrapping around when trace_repeat is true."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    distribution: str = "uniform"
    loss_pct: float = 0.0
    order: str = "keep"
    delay_corr_pct: float = 0.0
    loss_model: str = "random"
    loss_corr_pct: float = 0.0
    loss_args: tuple[float, ...] = ()
    duplicate_pct: float = 0.0
    duplicate_corr_pct: float = 0.0
    reorder_pct: float = 0.0
    reorder_corr_pct: float = 0.0
    reorder_gap: int = 0
    corrupt_pct: float = 0.0
    corrupt_corr_pct: float = 0.0
    rate_bps: float = 0.0
    overhead_bytes: int = 0
    schedule: str = ""
    schedule_mean_ms: float = 0.0
    schedule_amplitude_ms: float = 0.0
    schedule_period_s: float = 1.0
    spec: str = ""
    trace_csv: str = ""
    trace_repeat: bool = False

    def __post_init__(self) -> None:
        _positive(self.delay_ms, "delay_ms", allow_zero=True)
        _positive(self.jitter_ms, "jitter_ms", allow_zero=True)
        _choice(self.distribution, DISTRIBUTIONS, "distribution")
        _choice(self.order, ORDERS, "order")
        _choice(self.loss_model, LOSS_MODELS, "loss_model")
        if self.schedule:
            _choice(self.schedule, LINK_SCHEDULES, "schedule")
            if not 0 <= self.schedule_amplitude_ms <= self.schedule_mean_ms:
                raise ConfigError("schedule_amplitude_ms must lie in [0, schedule_mean_ms]")
        for key in ("delay_corr_pct", "loss_corr_pct", "duplicate_pct", "duplicate_corr_pct", "reorder_pct",
                    "reorder_corr_pct", "corrupt_pct", "corrupt_corr_pct"):
            if not 0.0 <= getattr(self, key) <= 100.0:
                raise ConfigError(f"{key} = {getattr(self, key)} must lie in [0, 100]")
        if any(not 0.0 <= a <= 100.0 for a in self.loss_args):
            raise ConfigError("loss_args are percentages in [0, 100]")
        if self.loss_model != "random" and not self.loss_args:
            raise ConfigError(f"loss_model '{self.loss_model}' needs loss_args, e.g. [1, 10] for gemodel p r")
        _positive(self.rate_bps, "rate_bps", allow_zero=True)
        if self.reorder_gap < 0 or self.overhead_bytes < 0:
            raise ConfigError("reorder_gap and overhead_bytes must be >= 0")
        if not 0.0 <= self.loss_pct <= 100.0:
            raise ConfigError(f"loss_pct = {self.loss_pct} must lie in [0, 100]")


@dataclass(frozen=True)
class NetemSection:
    """up: robot -> cloud; down: cloud -> robot."""

    up: LinkSection = field(default_factory=LinkSection)
    down: LinkSection = field(default_factory=LinkSection)


@dataclass(frozen=True)
class Scenario:
    """A whole scenario. ``source`` is the file it came from (None for built ones)."""

    scenario: ScenarioSection = field(default_factory=ScenarioSection)
    robot: RobotSection = field(default_factory=RobotSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    reference: ReferenceSection = field(default_factory=ReferenceSection)
    tdpa: TdpaSection = field(default_factory=TdpaSection)
    netem: NetemSection = field(default_factory=NetemSection)
    variant: str = "modified"
    source: str | None = None

    def __post_init__(self) -> None:
        _choice(self.variant, VARIANTS, "variant")
        if self.tdpa.drift_compensation:
            # Schur check without the model: a full matrix is checked here, a diagonal per entry.
            k = np.asarray(self.tdpa.k_pos, dtype=float)
            self.tdpa.check_schur(self.scenario.ts_s, k.shape[0] if k.ndim == 2 else k.size)

    def model_path(self) -> Path:
        """The robot's MJCF (``robot.model``), for Pinocchio: a path (relative to the config's folder) or a bundled name."""
        return self._find_model(self.robot.model, "robot.model")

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
        raise ConfigError("the robot_node package is not installed; cannot find bundled models")
    return Path(next(iter(spec.submodule_search_locations))) / "models"


def presets_dir() -> Path:
    """The bundled scenario presets (the ``configs`` package data)."""
    spec = find_spec("configs")
    if spec is None or not spec.submodule_search_locations:
        raise ConfigError("the configs package is not installed; no bundled presets")
    return Path(next(iter(spec.submodule_search_locations)))


def preset_names() -> list[str]:
    return sorted(p.stem for p in presets_dir().glob("*.toml"))


# --- building typed sections from plain dicts ------------------------------------------------------


def _coerce(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key} must be a table, got {type(value).__name__}")
        return build(tp, value, prefix=f"{key}.")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} = {value!r} must be an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} = {value!r} must be a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r} must be a string")
        return value
    if origin is tuple:
        items = value if isinstance(value, (list, tuple)) else [value]
        (item_tp, _) = typing.get_args(tp)
        if item_tp is Any:  # numbers or lists of numbers (matrices)
            return tuple(_coerce(tuple[float, ...], v, key) if isinstance(v, (list, tuple))
                         else _coerce(float, v, key) for v in items)
        return tuple(_coerce(item_tp, v, key) for v in items)
    raise ConfigError(f"{key}: unsupported type {tp}")  # a programming error, named for the reader


def build(cls: type, data: Mapping[str, Any], *, prefix: str = "") -> Any:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys with a close-match suggestion."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name != "source"]
    for key in data:
        if key not in names:
            hint = difflib.get_close_matches(key, names, n=1)
            extra = f"; did you mean '{prefix}{hint[0]}'?" if hint else ""
            raise ConfigError(f"unknown key '{prefix}{key}'{extra} (valid: {', '.join(prefix + n for n in names)})")
    kwargs = {k: _coerce(hints[k], v, f"{prefix}{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError as exc:  # section checks name their field; add where the section sits
        raise ConfigError(f"{prefix}{exc}") from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``KEY=VALUE`` (dotted key, TOML value; a bare word is a string)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set '{text}': expected KEY=VALUE, e.g. tdpa.eta=0.5 or netem.up.delay_ms=20")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def _set(tree: dict[str, Any], path: list[str], value: Any) -> None:
    node = tree
    for part in path[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set {'.'.join(path)}: '{part}' is a value, not a table")
        node = child
    node[path[-1]] = value


def resolve_source(name_or_path: str) -> Path:
    """A scenario argument: a TOML path, or the name of a bundled preset."""
    path = Path(name_or_path).expanduser()
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"scenario file '{name_or_path}' does not exist")
        return path
    preset = presets_dir() / f"{name_or_path}.toml"
    if preset.is_file():
        return preset
    names = preset_names()
    hint = difflib.get_close_matches(name_or_path, names, n=1)
    extra = f" (did you mean '{hint[0]}'?)" if hint else ""
    raise ConfigError(f"no scenario file or preset '{name_or_path}'{extra}; presets: {', '.join(names)}")


def load_scenario(name_or_path: str, *, variant: str | None = None, overrides: list[str] = (),
                  seed: int | None = None) -> Scenario:
    """Load a scenario file or preset, then apply the variant, ``--set`` overrides and the seed."""
    path = resolve_source(name_or_path)
    try:
        tree = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    tree.setdefault("scenario", {}).setdefault("name", path.stem)
    if variant is not None:
        tree["variant"] = variant
    chosen = tree.get("variant", "modified")
    if isinstance(chosen, str) and chosen in VARIANT_SETTINGS:
        for key, value in VARIANT_SETTINGS[chosen].items():
            _set(tree, ["tdpa", key], value)
    for text in overrides:
        key, value = parse_override(text)
        _set(tree, key, value)
    if seed is not None:
        _set(tree, ["scenario", "seed"], seed)
    scenario = build(Scenario, tree)
    return dataclasses.replace(scenario, source=str(path))
