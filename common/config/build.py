"""Building the typed config sections from plain dicts (parsed TOML): coercing each value to its field's
type, rejecting unknown keys with a close-match suggestion, and the ``--set KEY=VALUE`` overrides.

A section that holds plugins' keys builds itself (``from_table``) with these helpers.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
import types
import typing
from typing import Any, Mapping

from common.config.fields import choice
from common.errors import ConfigError, LocalError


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


def key_fields(cls: type) -> list[dataclasses.Field]:
    """The fields of ``cls`` that are keys of its table: all but ``source``, the plugins' (built by from_table)
    and the derived ones (filled in when the scenario loads, e.g. the wave scheme's joint inertias)."""
    return [f for f in dataclasses.fields(cls) if f.name != "source" and not f.metadata.get("plugins")
            and not f.metadata.get("derived")]


def _keys(cls: type) -> list[str]:
    """The keys of a table of ``cls`` (:func:`key_fields`)."""
    return [f.name for f in key_fields(cls)]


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


def build_plugin(data: Mapping[str, Any], prefix: str, plugins: Mapping[str, Any], default: str,
                 what: str) -> tuple[str, Any]:
    """(name, its config) of a table whose ``name`` (default ``default``) picks one of ``plugins`` (each
    with a ``config`` dataclass) and whose other keys are that plugin's own: a key of another plugin is
    named as such, any other is unknown. ``what``: the plugins' kind, for the errors."""
    name = _coerce(str, data.get("name", default), f"{prefix}name")
    choice(name, tuple(plugins), f"{prefix}name")
    own = _keys(plugins[name].config)
    for key in data:
        if key == "name" or key in own:
            continue
        if any(key in _keys(p.config) for p in plugins.values()):
            raise ConfigError(f"{prefix}{key}: not a key of {what} '{name}' (its keys: {', '.join(own)})")
        raise _unknown_key(key, prefix, ["name", *own])
    return name, build(plugins[name].config, {k: v for k, v in data.items() if k != "name"}, prefix=prefix)


def build_plugin_tables(data: Mapping[str, Any], prefix: str, plugins: Mapping[str, Any], default: str,
                        what: str) -> tuple[str, Any]:
    """As :func:`build_plugin`, but each plugin may also keep its keys in a table of its own name inside this one
    (``[teleop.tracker.nftsm]``), whichever plugin ``name`` picks: a file then holds every plugin's settings,
    and ``--set ….name=…`` switches between them. The picked plugin's keys may sit in either place, not in
    both; the other plugins' tables are built too, so that a typo in one fails the same."""
    tables = {k: v for k, v in data.items() if k in plugins and isinstance(v, Mapping)}
    for other, table in tables.items():
        build(plugins[other].config, table, prefix=f"{prefix}{other}.")
    flat = {k: v for k, v in data.items() if k not in tables}
    name, _ = build_plugin(flat, prefix, plugins, default, what)  # checks the name and the flat keys
    own = tables.get(name, {})
    both = sorted(set(own) & (set(flat) - {"name"}))
    if both:
        raise ConfigError(f"{prefix}{both[0]} and {prefix}{name}.{both[0]}: set it in one place")
    merged = {**{k: v for k, v in flat.items() if k != "name"}, **own}
    return name, build(plugins[name].config, merged, prefix=prefix)


def settle_plugin(section: Any, plugins: Mapping[str, Any], what: str) -> None:
    """The checks of a frozen section whose ``name`` picks one of ``plugins`` and whose ``params`` are that
    plugin's config (``what``: the plugins' kind): the name is one of them, and None params become its defaults."""
    choice(section.name, tuple(plugins), "name")
    config = plugins[section.name].config
    if section.params is None:
        object.__setattr__(section, "params", config())  # frozen: the one write, at construction
    elif not isinstance(section.params, config):
        raise LocalError(f"{what} params {type(section.params).__name__} do not fit {what} '{section.name}' "
                         f"(its config is {config.__name__})")


def plugin_tables(plugins: Mapping[str, Any], skip: tuple[str, ...] = ()) -> list[tuple[str, str, type]]:
    """For docs/CONFIG.md: (subtable: none, the condition, the config) per plugin by name, but ``skip``'s."""
    return [("", f'name = "{name}"', plugin.config) for name, plugin in sorted(plugins.items()) if name not in skip]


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
