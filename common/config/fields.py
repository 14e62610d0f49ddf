"""What a config dataclass is made of: each key's documentation (:func:`doc`) and the value checks.

Apart from the sections (common/config/) so that the plugins' own config dataclasses (common/channel/,
cloud_node/controllers/) use them without importing common.config.tdpa or common.config.scenario, which
import their registries.
"""

from __future__ import annotations

import difflib

import numpy as np

from common.errors import ConfigError


def doc(unit: str, valid: str, meaning: str) -> dict[str, str]:
    """A key's documentation, as ``field(metadata=...)``: its unit ("—" for none), valid values, meaning."""
    return {"unit": unit, "valid": valid, "meaning": meaning}


def one_of(choices: tuple[str, ...]) -> str:
    """The choices as a ``valid`` text: ``"a", "b"``."""
    return ", ".join(f'"{c}"' for c in choices)


def choice(value: str, choices: tuple[str, ...], key: str) -> None:
    """Raise ConfigError unless ``value`` is one of ``choices``, with a close match and all of them."""
    if value not in choices:
        hint = difflib.get_close_matches(value, choices, n=1)
        extra = f" (did you mean '{hint[0]}'?)" if hint else ""
        raise ConfigError(f"{key} = '{value}' is not valid{extra}; choose one of: {', '.join(choices)}")


def positive(value: float, key: str, *, allow_zero: bool = False) -> None:
    """Raise ConfigError unless ``value`` is finite and > 0 (>= 0 with ``allow_zero``)."""
    if not (value >= 0 if allow_zero else value > 0) or not np.isfinite(value):
        raise ConfigError(f"{key} = {value} must be {'>= 0' if allow_zero else '> 0'} and finite")


def per_joint(values: tuple[float, ...], key: str, n: int) -> np.ndarray:
    """A key's values (1 or ``n`` of them) as shape (n,); a ConfigError naming ``key`` otherwise."""
    if len(values) not in (1, n):
        raise ConfigError(f"{key} needs 1 value or one per joint ({n}), got {len(values)}")
    return np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy()
