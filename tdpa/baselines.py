"""The methods the second paper compares, as named baselines of a tele-operation scenario: each a set of config
overrides (``--set`` forms) over the scenario's own keys. ``tdpa sweep --baselines`` runs them on the same seeds
and networks (docs/SHARED_CONTROL.md, "The experiments")."""

from __future__ import annotations

from dataclasses import dataclass

from common.errors import ConfigError

_NFTSM = ("teleop.tracker.name='nftsm'", "observer.name='disturbance'", "teleop.replay_torque='none'")


@dataclass(frozen=True)
class Baseline:
    """A compared method: its ``name``, what it is, and the ``overrides`` that make a scenario run it."""

    name: str
    description: str
    overrides: tuple[str, ...]


BASELINES: dict[str, Baseline] = {b.name: b for b in (
    Baseline("nftsm", "the paper's: the NFTSM with torque tracking, the observer's estimate compensated", _NFTSM),
    Baseline("computed-torque", "computed torque on the proxy or the replay, the recorded contact torque fed "
             "forward", ("teleop.tracker.name='computed_torque'", "teleop.replay_torque='feedforward'")),
    Baseline("position-replay", "the paper's [16]-like baseline: computed torque replaying the positions alone, "
             "no torque", ("teleop.tracker.name='computed_torque'", "teleop.replay_torque='none'")),
    Baseline("raw-positions", "the paper's [13]-like baseline: the delayed positions, no wave and no PC, the NFTSM "
             "on them", ("teleop.channel='raw-positions'", *_NFTSM)),
)}


def baseline(name: str) -> Baseline:
    """The baseline ``name``; a ConfigError names the valid ones."""
    try:
        return BASELINES[name]
    except KeyError:
        raise ConfigError(f"baseline '{name}' is not valid; choose one of: {', '.join(BASELINES)}") from None
