"""Typed scenario configuration, loaded from TOML files (bundled presets live in ``configs/``).

Every section is a frozen dataclass validated at construction. Unknown keys are rejected with a
close-match suggestion, bad values with the valid choices. All of it raises :class:`ConfigError`.
Each key's unit, valid values and meaning sit in its field's metadata (:func:`doc`), which
``tdpa config-doc`` renders as docs/CONFIG.md. The plugins own their keys: a channel scheme's are its
config dataclass in ``[tdpa.<scheme>]`` (common/channel/), a controller's the rest of ``[controller]``
(common/controller.py); the sections holding them build them from the live registries (``from_table``).

Layering: file -> variant (``no-tdpa`` | ``baseline`` | ``modified``) -> ``--set KEY=VALUE`` overrides
-> ``--seed``. An explicit variant (``--variant``) sets its [tdpa] switches (with ``tdpa.energy.shortage``)
over the file's; the file's own top-level ``variant`` only fills the switches its [tdpa] leaves out.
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

from common.errors import ConfigError, EnvironmentFailure, LocalError
from common.channel import SCHEMES as CHANNEL_SCHEMES
from common.controller import controllers
from common.schema import choice, doc, one_of, positive

VARIANTS: tuple[str, ...] = ("no-tdpa", "baseline", "modified")
# What each variant sets below [tdpa], a scheme's own switch by its subtable ("energy.shortage": only
# a run of that scheme compares it, TdpaSection.setting). The framework before the paper is "baseline".
VARIANT_SETTINGS: dict[str, dict[str, bool]] = {
    "no-tdpa": {"enabled": False, "drift_compensation": False, "energy.shortage": False},
    "baseline": {"enabled": True, "drift_compensation": False, "energy.shortage": False},
    "modified": {"enabled": True, "drift_compensation": True, "energy.shortage": True},
}
CUSTOM = "custom"  # what a run reports whose switches match no variant; never a variant to choose
SCHEMES: tuple[str, ...] = tuple(CHANNEL_SCHEMES)  # the registered channel schemes (common/channel/)
DISTRIBUTIONS: tuple[str, ...] = ("uniform", "normal", "pareto", "paretonormal", "gamma")
ORDERS: tuple[str, ...] = ("keep", "reorder")
LOSS_MODELS: tuple[str, ...] = ("random", "gemodel", "state")
LINK_SCHEDULES: tuple[str, ...] = ("sharp", "sine")
REFERENCE_KINDS: tuple[str, ...] = ("point", "circle")
FAULT_KINDS: tuple[str, ...] = ("kill", "freeze", "blackout", "burst", "replay")
FAULT_NODES: tuple[str, ...] = ("robot", "cloud")
FAULT_LINKS: tuple[str, ...] = ("up", "down", "both")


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
    """The cloud's controller: ``name`` picks a plugin (common/controller.py; the bundled ones are in
    cloud_node/controllers/), and the other keys of [controller] are that controller's own (a table each, below)."""

    name: str = field(default="cartesian_pd", metadata=doc(
        "—", "a registered controller (the tables below)", "The controller, by name."))
    params: Any = field(default=None, metadata={"plugins": True})  # its config dataclass; None: the defaults

    def __post_init__(self) -> None:
        plugins = controllers()
        choice(self.name, tuple(plugins), "name")
        config = plugins[self.name].config
        if self.params is None:
            object.__setattr__(self, "params", config())  # frozen: the one write, at construction
        elif not isinstance(self.params, config):
            raise LocalError(f"controller params {type(self.params).__name__} do not fit controller "
                             f"'{self.name}' (its config is {config.__name__})")

    @classmethod
    def from_table(cls, data: Mapping[str, Any], prefix: str) -> "ControllerSection":
        """[controller]: ``name``, then the named controller's own keys, built by its config dataclass."""
        plugins = controllers()
        name = _coerce(str, data.get("name", cls.name), f"{prefix}name")
        choice(name, tuple(plugins), f"{prefix}name")
        own = _keys(plugins[name].config)
        for key in data:
            if key == "name" or key in own:
                continue
            if any(key in _keys(p.config) for p in plugins.values()):
                raise ConfigError(f"{prefix}{key}: not a key of controller '{name}' (its keys: {', '.join(own)})")
            raise _unknown_key(key, prefix, ["name", *own])
        return cls(name, build(plugins[name].config, {k: v for k, v in data.items() if k != "name"}, prefix=prefix))

    @classmethod
    def plugin_tables(cls) -> list[tuple[str, str, type]]:
        """For docs/CONFIG.md: (subtable: none, the condition, the config) per registered controller, by name."""
        return [("", f'name = "{name}"', plugin.config) for name, plugin in sorted(controllers().items())]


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
class TdpaSection:
    """Channel passivation: the scheme, its PO/PC switch and the drift correction every scheme has.

    Each scheme's own keys sit in its subtable ([tdpa.energy], [tdpa.wave]; common/channel/), not flat in
    [tdpa]: a sweep switches schemes on one file (``--set tdpa.scheme=wave`` on a preset that sets the
    energy scheme's eta), where flat keys would be either refused or silently ignored. Every subtable is
    checked by its own scheme whichever is selected; only the selected scheme's (``TdpaSection.own``) is
    used, and only it enters the digest (common/shared_config.py)."""

    scheme: str = field(default="energy", metadata=doc(
        "—", one_of(SCHEMES), '"energy": the first paper\'s TDPA; "wave": wave variables with the wave-domain '
        "PO/PC of the second paper (common/wave_port.py)."))
    enabled: bool = field(default=True, metadata=doc("—", "true, false", "PO/PC active; false: observe only."))
    drift_compensation: bool = field(default=True, metadata=doc(
        "—", "true, false", "Drift compensation (eq. 20), in the energy scheme by the method tdpa.energy.drift; "
        "in the wave scheme, the position channel: the transmitted q_r corrects the incoming wave before the "
        "observer."))
    k_pos: tuple[Any, ...] = field(default=(5.0,), metadata=doc(
        "1/s", "a number, a list (diagonal) or a square list of lists, 1 or n per side; with drift_compensation "
        "I - ts*K_pos must be Schur (diagonal: 0 < k < 2/ts)", "The drift gain K_pos."))
    # (scheme name, its config) for every registered scheme, in registry order; a tuple keeps it hashable
    params: tuple[tuple[str, Any], ...] = field(default=(), metadata={"plugins": True})

    def __post_init__(self) -> None:
        choice(self.scheme, tuple(CHANNEL_SCHEMES), "scheme")  # the live registry: a plugin may add one
        given = dict(self.params)
        for name, cfg in given.items():
            if name in CHANNEL_SCHEMES and not isinstance(cfg, CHANNEL_SCHEMES[name].config):
                raise LocalError(f"tdpa params of scheme '{name}' are a {type(cfg).__name__}, not its "
                                 f"{CHANNEL_SCHEMES[name].config.__name__}")
        # frozen: the one write, at construction; a scheme left out gets its defaults
        object.__setattr__(self, "params", tuple((name, given[name] if name in given else s.config())
                                                 for name, s in CHANNEL_SCHEMES.items()))
        rows = [r if isinstance(r, tuple) else None for r in self.k_pos]
        if any(r is not None for r in rows) and (any(r is None for r in rows) or any(len(r) != len(rows) for r in rows)):
            raise ConfigError("k_pos must be a scalar, a list (diagonal) or a square list of lists")

    @classmethod
    def from_table(cls, data: Mapping[str, Any], prefix: str) -> "TdpaSection":
        """[tdpa]: its own keys, and a subtable per registered scheme built by that scheme's config."""
        names = [*_keys(cls), *CHANNEL_SCHEMES]
        for key in data:
            if key not in names:
                owners = [n for n, s in CHANNEL_SCHEMES.items() if key in _keys(s.config)]
                if owners:  # a key of the flat [tdpa] of old: say where it lives now
                    raise ConfigError(f"unknown key '{prefix}{key}'; " + "; ".join(
                        f"the {n} scheme's keys are under [{prefix}{n}]: {prefix}{n}.{key}" for n in owners))
                # close matches among the schemes' keys too, also as "<scheme>_<key>" (e.g. wave_b of old)
                raise _unknown_key(key, prefix, names, elsewhere={
                    alias: f"{prefix}{n}.{k}" for n, s in CHANNEL_SCHEMES.items() for k in _keys(s.config)
                    for alias in (k, f"{n}_{k}")})
        for n, s in CHANNEL_SCHEMES.items():
            sub = data.get(n, {})
            for key in sub if isinstance(sub, Mapping) else ():  # (not a table: _coerce says so)
                if key not in _keys(s.config):
                    raise _unknown_key(key, f"{prefix}{n}.", _keys(s.config), whose=f"the {n} scheme's")
        params = tuple((n, _coerce(s.config, data.get(n, {}), f"{prefix}{n}")) for n, s in CHANNEL_SCHEMES.items())
        return _build_fields(cls, {k: v for k, v in data.items() if k not in CHANNEL_SCHEMES}, prefix=prefix,
                             params=params)

    @classmethod
    def plugin_tables(cls) -> list[tuple[str, str, type]]:
        """For docs/CONFIG.md: (subtable, no condition, the config) per registered scheme, by name."""
        return [(name, "", CHANNEL_SCHEMES[name].config) for name in sorted(CHANNEL_SCHEMES)]

    @property
    def own(self) -> Any:
        """The selected scheme's config, its [tdpa.<scheme>] (e.g. common.channel.energy.EnergyConfig)."""
        return dict(self.params)[self.scheme]

    def setting(self, path: str) -> Any:
        """A value by its path below [tdpa]: a key of its own ("enabled") or of a scheme ("energy.shortage")."""
        scheme, _, key = path.rpartition(".")
        return getattr(dict(self.params)[scheme] if scheme else self, key)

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


def variant_of(tdpa: TdpaSection) -> str:
    """The variant whose switches (VARIANT_SETTINGS) ``tdpa`` has, else ``CUSTOM``: [tdpa]'s own, and of
    the schemes' switches only the selected scheme's (a wave run has no shortage augmentation)."""
    def applies(path: str) -> bool:
        scheme = path.rpartition(".")[0]
        return not scheme or scheme == tdpa.scheme

    return next((v for v in VARIANTS if all(tdpa.setting(k) == on for k, on in VARIANT_SETTINGS[v].items()
                                            if applies(k))), CUSTOM)


# The LinkSection keys that combine with a spec; the spec's words stand for all the others.
_WITH_SPEC: tuple[str, ...] = ("spec", "trace_csv", "trace_repeat")


@dataclass(frozen=True)
class LinkSection:
    """One direction of the emulated network, with the meanings of tc-netem (netem/spec.py)."""

    delay_ms: float = field(default=0.0, metadata=doc("ms", ">= 0, finite", "Base one-way delay."))
    jitter_ms: float = field(default=0.0, metadata=doc("ms", ">= 0, finite", "Delay jitter, drawn from distribution."))
    distribution: str = field(default="uniform", metadata=doc(
        "—", one_of(DISTRIBUTIONS), '"uniform": delay ± jitter; the others: standard deviation jitter '
        "(netem/delay.py)."))
    loss_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", 'Random loss (loss_model "random").'))
    order: str = field(default="keep", metadata=doc(
        "—", one_of(ORDERS), '"keep": packets leave in order (netem with a pfifo child); "reorder": jitter may '
        "reorder them (netem's own tfifo)."))
    delay_corr_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", "Correlation of successive delays."))
    loss_model: str = field(default="random", metadata=doc(
        "—", one_of(LOSS_MODELS), '"random": loss_pct with loss_corr_pct; "gemodel" (Gilbert-Elliott) and '
        '"state" (4-state Markov) take loss_args.'))
    loss_corr_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", "Correlation of random loss."))
    loss_args: tuple[float, ...] = field(default=(), metadata=doc(
        "%", 'each in [0, 100]; needed unless loss_model is "random"', "The loss model's parameters, as netem's "
        "`loss gemodel p [r [1-h [1-k]]]` or `loss state p13 [p31 [p32 [p23 [p14]]]]`."))
    duplicate_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", "Packets sent twice."))
    duplicate_corr_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", "Correlation of duplication."))
    reorder_pct: float = field(default=0.0, metadata=doc(
        "%", "[0, 100]", "Packets sent at once, ahead of the delayed queue."))
    reorder_corr_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", "Correlation of reordering."))
    reorder_gap: int = field(default=0, metadata=doc(
        "packets", ">= 0", "At most every reorder_gap-th packet is sent at once (0: no gap)."))
    corrupt_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", "Packets with one bit flipped."))
    corrupt_corr_pct: float = field(default=0.0, metadata=doc("%", "[0, 100]", "Correlation of corruption."))
    rate_bps: float = field(default=0.0, metadata=doc(
        "bit/s", ">= 0, finite (0: unlimited)", "Rate at which packets are serialised."))
    overhead_bytes: int = field(default=0, metadata=doc(
        "bytes", ">= 0", "Per-packet overhead counted by the rate."))
    schedule: str = field(default="", metadata=doc(
        "—", one_of(("",) + LINK_SCHEDULES), 'A time-varying base delay: "sine" (mean ± amplitude over '
        'schedule_period_s) or "sharp" (the second paper\'s sharply varying delay, a seeded walk); "": none.'))
    schedule_mean_ms: float = field(default=0.0, metadata=doc(
        "ms", ">= schedule_amplitude_ms (with a schedule)", "The schedule's mean delay."))
    schedule_amplitude_ms: float = field(default=0.0, metadata=doc(
        "ms", "[0, schedule_mean_ms] (with a schedule)", "The schedule's variation about its mean."))
    schedule_period_s: float = field(default=1.0, metadata=doc(
        "s", '> 0 for "sine" (checked when the link is built)', "The sine schedule's period."))
    spec: str = field(default="", metadata=doc(
        "—", "empty, or tc-netem words; not with any key above off its default",
        'The same in tc-netem words, e.g. "delay 40ms 2ms loss 3%": give it or the keys above, not both '
        "(`--set \"netem.up={spec = '...'}\"` replaces a file's whole table)."))
    trace_csv: str = field(default="", metadata=doc(
        "—", "empty, or a CSV file", "A `time_s, delay_ms[, lost]` trace replayed as the base delay (a path "
        "relative to the config file)."))
    trace_repeat: bool = field(default=False, metadata=doc(
        "—", "true, false", "Wrap the trace around at its end."))

    def __post_init__(self) -> None:
        positive(self.delay_ms, "delay_ms", allow_zero=True)
        positive(self.jitter_ms, "jitter_ms", allow_zero=True)
        choice(self.distribution, DISTRIBUTIONS, "distribution")
        choice(self.order, ORDERS, "order")
        choice(self.loss_model, LOSS_MODELS, "loss_model")
        if self.schedule:
            choice(self.schedule, LINK_SCHEDULES, "schedule")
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
        positive(self.rate_bps, "rate_bps", allow_zero=True)
        if self.reorder_gap < 0 or self.overhead_bytes < 0:
            raise ConfigError("reorder_gap and overhead_bytes must be >= 0")
        if not 0.0 <= self.loss_pct <= 100.0:
            raise ConfigError(f"loss_pct = {self.loss_pct} must lie in [0, 100]")
        if self.spec and (given := self.given_fields()):  # which of the two to drop is the author's call
            raise ConfigError(f"spec: give spec or fields ({', '.join(given)}), not both; to put a spec in "
                              "place of a file's fields, --set the whole table, e.g. "
                              "--set \"netem.up={spec = 'delay 40ms'}\"")

    def given_fields(self) -> tuple[str, ...]:
        """The keys a spec stands for that differ from their defaults, in field order."""
        return tuple(f.name for f in dataclasses.fields(self)
                     if f.name not in _WITH_SPEC and getattr(self, f.name) != f.default)


@dataclass(frozen=True)
class NetemSection:
    """up: robot -> cloud; down: cloud -> robot."""

    up: LinkSection = field(default_factory=LinkSection)
    down: LinkSection = field(default_factory=LinkSection)


@dataclass(frozen=True)
class FaultSection:
    """One fault of the lockstep simulation (``[[faults]]``; tdpa/faults.py), from at_s [s] of virtual time:

    * kill: ``node`` dies (its process ends, its socket closes); restart_after_ms [ms] >= 0 starts it
      again after that long as a new process, with a new session id; < 0: never. A killed robot's arm
      is held by its brakes (the plant stands still) until the new robot process takes over.
    * freeze: ``node`` takes no step for duration_ms [ms]; what arrives for it queues in its socket and
      is read at once when it resumes. A frozen robot's motors hold the last torque.
    * blackout: ``link`` ("up": robot -> cloud, "down", "both") carries nothing for duration_ms [ms]
      (inf: to the end): what it would send or deliver meanwhile is lost.
    * burst: ``link`` holds what it would deliver for duration_ms [ms], then delivers all of it at once.
    * replay: at at_s, copies of what ``link`` delivered in the last duration_ms [ms] arrive again.
    """

    kind: str = field(default="", metadata=doc("—", one_of(FAULT_KINDS), "What the fault does (above); required."))
    at_s: float = field(default=0.0, metadata=doc("s", ">= 0, finite", "The virtual time it starts at."))
    node: str = field(default="", metadata=doc(
        "—", f'{one_of(FAULT_NODES)} for kill and freeze; "" for the others', "The node it hits."))
    link: str = field(default="", metadata=doc(
        "—", f'{one_of(FAULT_LINKS)} for the others; "" for kill and freeze',
        '"up": robot -> cloud, "down": cloud -> robot, or "both".'))
    duration_ms: float = field(default=0.0, metadata=doc(
        "ms", "kill: 0; the others: > 0 and finite (blackout: inf = to the end)",
        "How long a freeze, blackout or burst lasts; for replay, how far back it copies."))
    restart_after_ms: float = field(default=-1.0, metadata=doc(
        "ms", "kill: finite (< 0: never); the others: -1", "Kill only: the node starts again this long after, "
        "as a new process with a new session id."))

    def __post_init__(self) -> None:
        choice(self.kind, FAULT_KINDS, "kind")
        positive(self.at_s, "at_s", allow_zero=True)
        if self.kind in ("kill", "freeze"):
            choice(self.node, FAULT_NODES, "node")
            if self.link:
                raise ConfigError(f"link = '{self.link}': a {self.kind} fault names a node, not a link")
        else:
            choice(self.link, FAULT_LINKS, "link")
            if self.node:
                raise ConfigError(f"node = '{self.node}': a {self.kind} fault names a link, not a node")
        if self.kind == "kill":
            if self.duration_ms:
                raise ConfigError("duration_ms: a kill fault lasts until restart_after_ms (< 0: never)")
            if not np.isfinite(self.restart_after_ms):
                raise ConfigError(f"restart_after_ms = {self.restart_after_ms} must be finite (< 0: never)")
        else:
            if self.restart_after_ms != -1.0:
                raise ConfigError(f"restart_after_ms: only a kill fault restarts a node, not a {self.kind}")
            if not self.duration_ms > 0 or (self.kind != "blackout" and not np.isfinite(self.duration_ms)):
                raise ConfigError(f"duration_ms = {self.duration_ms} must be > 0 and finite"
                                  + (" (inf: to the end)" if self.kind == "blackout" else ""))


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
        raise EnvironmentFailure("the robot_node package is not installed; cannot find bundled models")
    return Path(next(iter(spec.submodule_search_locations))) / "models"


def presets_dir() -> Path:
    """The bundled scenario presets (the ``configs`` package data)."""
    spec = find_spec("configs")
    if spec is None or not spec.submodule_search_locations:
        raise EnvironmentFailure("the configs package is not installed; no bundled presets")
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
    raise LocalError(f"{key}: unsupported type {tp}")  # a programming error, named for the reader


def build(cls: type, data: Mapping[str, Any], *, prefix: str = "") -> Any:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys with a close-match suggestion. A class
    with a ``from_table(data, prefix)`` classmethod builds itself: a section that holds plugins' keys."""
    if hasattr(cls, "from_table"):
        return cls.from_table(data, prefix)
    return _build_fields(cls, data, prefix=prefix)


def _keys(cls: type) -> list[str]:
    """The keys of a table of ``cls``: its fields but ``source`` and the plugins' (built by from_table)."""
    return [f.name for f in dataclasses.fields(cls) if f.name != "source" and not f.metadata.get("plugins")]


def _build_fields(cls: type, data: Mapping[str, Any], *, prefix: str, **built: Any) -> Any:
    """``cls`` from ``data``, whose keys must be among :func:`_keys`, and the fields ``built`` already."""
    hints = typing.get_type_hints(cls)
    names = _keys(cls)
    for key in data:
        if key not in names:
            raise _unknown_key(key, prefix, names)
    kwargs = {k: _coerce(hints[k], v, f"{prefix}{k}") for k, v in data.items()}
    try:
        return cls(**kwargs, **built)
    except ConfigError as exc:  # section checks name their field; add where the section sits
        raise ConfigError(f"{prefix}{exc}") from None


def _unknown_key(key: str, prefix: str, names: list[str], elsewhere: Mapping[str, str] | None = None,
                 whose: str = "") -> ConfigError:
    """``prefix + key`` is none of ``names``: the error, with a close match among them and ``elsewhere``
    (a key -> its whole path in another table), and the valid ones (as ``whose`` keys, when given)."""
    paths = {**(elsewhere or {}), **{n: prefix + n for n in names}}
    hint = difflib.get_close_matches(key, list(paths), n=1)
    extra = f"; did you mean '{paths[hint[0]]}'?" if hint else ""
    valid = f"{whose} keys: {', '.join(names)}" if whose else f"valid: {', '.join(prefix + n for n in names)}"
    return ConfigError(f"unknown key '{prefix}{key}'{extra} ({valid})")


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``KEY=VALUE`` (dotted key, TOML value; a bare word is a string)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set '{text}': expected KEY=VALUE, e.g. tdpa.energy.eta=0.5 or netem.up.delay_ms=20")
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


def _has(tree: Mapping[str, Any], path: list[str]) -> bool:
    """Whether ``tree`` holds a value at ``path``."""
    node: Any = tree
    for part in path:
        if not isinstance(node, Mapping) or part not in node:
            return False
        node = node[part]
    return True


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
    """Load a scenario file or preset, then apply the variant, ``--set`` overrides and the seed.

    ``variant`` (``--variant``, or ``--set variant=X``) sets its [tdpa] switches over the file's; without
    it the file's own top-level ``variant``, if any, fills only the switches its [tdpa] leaves out.
    """
    path = resolve_source(name_or_path)
    try:
        tree = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    tree.setdefault("scenario", {}).setdefault("name", path.stem)
    sets = [parse_override(text) for text in overrides]
    # --set variant=X is --variant X (the last one wins): it, too, is asked for on the command line
    variant = next((value for key, value in reversed(sets) if key == ["variant"]), variant)
    named = tree.pop("variant", None)  # not a Scenario field to pass: Scenario derives its variant
    chosen = variant if variant is not None else named
    if chosen is not None:
        chosen = _coerce(str, chosen, "variant")
        choice(chosen, VARIANTS, "variant")
        for key, value in VARIANT_SETTINGS[chosen].items():
            path = ["tdpa", *key.split(".")]
            if variant is not None or not _has(tree, path):  # the file's switches hold against its own variant
                _set(tree, path, value)
    for key, value in sets:
        if key != ["variant"]:
            _set(tree, key, value)
    if seed is not None:
        _set(tree, ["scenario", "seed"], seed)
    scenario = build(Scenario, tree)
    return dataclasses.replace(scenario, source=str(path))
