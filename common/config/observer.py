"""The [observer] section (the robot's or slave's torque observer) and [teleop.master_observer] (the master's):
``name`` picks a plugin (common/control/observer.py), the other keys of the table are its own."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from common.config.build import build_plugin, plugin_tables, settle_plugin
from common.config.fields import doc
from common.control.dynamics import Arm
from common.control.observer import OBSERVERS, Observer


@dataclass(frozen=True)
class ObserverSection:
    """A torque observer: ``name`` picks a plugin, the other keys of the table are its own."""

    name: str = field(default="none", metadata=doc(
        "—", "a registered observer (the tables below)", 'The torque observer, by name; "none": no estimate '
        "(the log's estimate is NaN)."))
    params: Any = field(default=None, metadata={"plugins": True})

    def __post_init__(self) -> None:
        settle_plugin(self, OBSERVERS, "observer")

    @classmethod
    def from_table(cls, data: Mapping[str, Any], prefix: str) -> "ObserverSection":
        return cls(*build_plugin(data, prefix, OBSERVERS, cls.name, "observer"))

    def build(self, arm: Arm, ts_s: float) -> Observer:
        """The observer on ``arm`` at the control period ts_s [s]."""
        return OBSERVERS[self.name].build(self.params, arm, ts_s)

    @classmethod
    def plugin_tables(cls) -> list[tuple[str, str, type]]:
        """For docs/CONFIG.md: a table per registered observer but "none" (no keys)."""
        return plugin_tables(OBSERVERS, skip=("none",))
