"""tc-netem's words for one direction of the emulated link, e.g. ``"delay 40ms 2ms loss 3%"``.

Supported here: ``delay TIME [JITTER] [distribution uniform|normal]`` and ``loss PERCENT``. Times take
a unit (``s``, ``ms``, ``us``); percentages may carry ``%``. A bad spec raises :class:`ConfigError`
naming the offending token and the valid words.
"""

from __future__ import annotations

import difflib
import re

from common.config import DISTRIBUTIONS, LinkSection
from common.errors import ConfigError

KEYWORDS = ("delay", "loss", "distribution")
_TIME = re.compile(r"^(\d+(?:\.\d*)?|\.\d+)(s|ms|us|usec|msec|sec)$")
_UNIT_MS = {"s": 1e3, "sec": 1e3, "ms": 1.0, "msec": 1.0, "us": 1e-3, "usec": 1e-3}


def _time_ms(token: str, spec: str) -> float:
    m = _TIME.match(token)
    if not m:
        raise ConfigError(f"netem spec '{spec}': '{token}' is not a time; write e.g. 40ms, 1.5s or 500us")
    return float(m.group(1)) * _UNIT_MS[m.group(2)]


def _percent(token: str, spec: str) -> float:
    try:
        value = float(token.rstrip("%"))
    except ValueError:
        raise ConfigError(f"netem spec '{spec}': '{token}' is not a percentage; write e.g. 3%") from None
    if not 0.0 <= value <= 100.0:
        raise ConfigError(f"netem spec '{spec}': loss {token} must lie in [0, 100] %")
    return value


def parse_spec(spec: str) -> LinkSection:
    """One direction's settings from tc-netem words."""
    tokens = spec.split()
    delay = jitter = loss = 0.0
    distribution = "uniform"
    i = 0
    while i < len(tokens):
        word = tokens[i]
        if word == "delay":
            if i + 1 >= len(tokens):
                raise ConfigError(f"netem spec '{spec}': 'delay' needs a time, e.g. delay 40ms")
            delay = _time_ms(tokens[i + 1], spec)
            i += 2
            if i < len(tokens) and _TIME.match(tokens[i]):
                jitter = _time_ms(tokens[i], spec)
                i += 1
        elif word == "loss":
            if i + 1 >= len(tokens):
                raise ConfigError(f"netem spec '{spec}': 'loss' needs a percentage, e.g. loss 3%")
            loss = _percent(tokens[i + 1], spec)
            i += 2
        elif word == "distribution":
            name = tokens[i + 1] if i + 1 < len(tokens) else ""
            if name not in DISTRIBUTIONS:
                raise ConfigError(f"netem spec '{spec}': distribution '{name}' is not one of {', '.join(DISTRIBUTIONS)}")
            distribution = name
            i += 2
        else:
            hint = difflib.get_close_matches(word, KEYWORDS, n=1)
            extra = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise ConfigError(f"netem spec '{spec}': unknown word '{word}'{extra}; valid: {', '.join(KEYWORDS)}")
    return LinkSection(delay_ms=delay, jitter_ms=jitter, distribution=distribution, loss_pct=loss)
