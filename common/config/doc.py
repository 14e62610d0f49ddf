"""docs/CONFIG.md, rendered from the scenario dataclasses' field metadata (:func:`common.config.fields.doc`),
with a table per plugin config (each channel scheme's subtable, each controller's keys) from the registries.

``tdpa config-doc`` prints it, ``--out FILE`` writes it, ``--check FILE`` says whether FILE is stale.
The output depends on the code only: no dates, no paths of this machine.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import typing
from pathlib import Path
from typing import Any

from common.config.build import key_fields
from common.config.tdpa import VARIANT_SETTINGS, VARIANTS
from common.config.scenario import Scenario

COMMAND = "tdpa config-doc --out docs/CONFIG.md"
COLUMNS = ("key", "type", "unit", "default", "valid", "meaning")
_TYPE_NAMES = {str: "string", float: "float", int: "integer", bool: "boolean", Any: "(float or array)"}


@dataclasses.dataclass(frozen=True)
class Table:
    """Keys of one class, written at one or more TOML paths (``("netem.up", "netem.down")``; ``("",)``: top level)."""

    paths: tuple[str, ...]
    array: bool  # an array of tables, [[path]]
    cls: type
    keys: tuple[dataclasses.Field, ...]
    intro: tuple[str, ...]  # docstrings, the outer container's first
    when: str = ""  # the condition under which a plugin's keys apply, e.g. 'name = "cartesian_pd"'


def _sub_table(tp: Any) -> tuple[type | None, bool]:
    """The dataclass a field's type holds as a table (and whether as an array of them), else None."""
    if dataclasses.is_dataclass(tp):
        return tp, False
    args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple and args and dataclasses.is_dataclass(args[0]):
        return args[0], True
    return None, False


def tables(cls: type = Scenario, paths: tuple[str, ...] = ("",), array: bool = False,
           intro: tuple[str, ...] = ()) -> list[Table]:
    """Every table of the scenario file in field order; sibling tables of one class (netem.up, netem.down)
    share one Table, and a container without keys of its own (NetemSection) hands its docstring down. A
    section holding plugins' keys (``plugin_tables``) is followed by a table per plugin."""
    hints = typing.get_type_hints(cls)
    keys: list[dataclasses.Field] = []
    groups: dict[tuple[type, bool], list[str]] = {}
    for f in key_fields(cls):  # (the plugins' configs get tables of their own, below)
        sub, sub_array = _sub_table(hints[f.name])
        if sub is None:
            keys.append(f)
        else:
            groups.setdefault((sub, sub_array), []).append(f.name)
    intro = intro + ((inspect.cleandoc(cls.__doc__),) if paths != ("",) else ())
    out = [Table(paths, array, cls, tuple(keys), intro)] if keys else []
    for subtable, when, config in cls.plugin_tables() if hasattr(cls, "plugin_tables") else ():
        out += _plugin_tables(tuple(f"{p}.{subtable}" if subtable else p for p in paths), config, when)
    for (sub, sub_array), names in groups.items():
        sub_paths = tuple(f"{p}.{n}" if p else n for n in names for p in paths)
        out += tables(sub, sub_paths, sub_array, () if keys else intro)
    return out


def _plugin_tables(paths: tuple[str, ...], config: type, when: str) -> list[Table]:
    """A plugin's keys at ``paths`` (under the condition ``when``), then each table it nests ([teleop.tracker.ppc])."""
    hints = typing.get_type_hints(config)
    fields = key_fields(config)
    if not fields:  # a plugin without keys (the setpoint scheme) has no table
        return []
    nested = [f for f in fields if dataclasses.is_dataclass(hints[f.name])]
    out = [Table(paths, False, config, tuple(f for f in fields if f not in nested),
                 (inspect.cleandoc(config.__doc__),), when)]
    for f in nested:
        out += _plugin_tables(tuple(f"{p}.{f.name}" for p in paths), hints[f.name], when)
    return out


def _toml(value: Any) -> str:
    """A default as a TOML value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)  # floats: 0.001, 1e-14, inf, nan are TOML too
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) is tuple:
        return f"array of {_type_name(typing.get_args(tp)[0])}"
    return _TYPE_NAMES[tp]


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _key_rows(table: Table) -> list[str]:
    hints = typing.get_type_hints(table.cls)
    # the variant switches among this table's keys: "energy.shortage" is the key shortage of [tdpa.energy]
    variant_keys = {k.rpartition(".")[2] for s in VARIANT_SETTINGS.values() for k in s
                    if f"tdpa.{k}".rpartition(".")[0] == table.paths[0]}
    rows = [_row(list(COLUMNS)), _row(["---"] * len(COLUMNS))]
    for f in table.keys:
        meaning = f.metadata["meaning"] + (" Set by `variant`." if f.name in variant_keys else "")
        rows.append(_row([f"`{f.name}`", _type_name(hints[f.name]), f.metadata["unit"],
                          _cell(f"`{_toml(f.default)}`"), _cell(f.metadata["valid"]), _cell(meaning)]))
    return rows


def _variant_rows() -> list[str]:
    switches = list(dict.fromkeys(k for v in VARIANTS for k in VARIANT_SETTINGS[v]))  # every switch, in order
    rows = [_row(["variant", *(f"tdpa.{k}" for k in switches)]), _row(["---"] * (len(switches) + 1))]
    rows += [_row([f"`{_toml(v)}`", *(_toml(VARIANT_SETTINGS[v][k]) if k in VARIANT_SETTINGS[v] else "—"
                                      for k in switches)]) for v in VARIANTS]
    return rows


def _heading(table: Table) -> str:
    if table.paths == ("",):
        return "Top-level keys"
    heading = " / ".join(f"`[[{p}]]`" if table.array else f"`[{p}]`" for p in table.paths)
    return f"{heading} with `{table.when}`" if table.when else heading


def render() -> str:
    """The markdown of docs/CONFIG.md."""
    lines = [
        "# Scenario configuration",
        "",
        f"<!-- Generated from common/config/ by `{COMMAND}` (`make config-doc`); do not edit by hand. -->",
        "",
        "A scenario is a TOML file or a bundled preset (`tdpa presets`). Its settings are layered: the file, "
        "then a variant's `[tdpa]` switches, then `--set KEY=VALUE` overrides (e.g. "
        "`--set netem.up.delay_ms=20`), then `--seed`. A variant given on the command line (`--variant`) sets "
        "its switches over the file's; the file's own `variant` only fills the switches its `[tdpa]` leaves out. "
        "Unknown keys are rejected with a close match, bad values with the valid "
        "choices. An array key also takes a single value (an array of one); a float key takes an integer.",
    ]
    for table in tables():
        lines += ["", f"## {_heading(table)}", ""]
        for text in table.intro:
            lines += [text, ""]
        if table.paths == ("",):
            lines += ["Written before the first table.", ""]
        lines += _key_rows(table)
        if table.paths == ("",):
            lines += ["", "What each variant sets:", "", *_variant_rows()]
    return "\n".join(lines) + "\n"


def stale(path: Path) -> str | None:
    """None when ``path`` holds what :func:`render` gives, else a one-line reason with the command to run."""
    fix = f"regenerate it: tdpa config-doc --out {path}"
    if not path.exists():
        return f"{path} does not exist; {fix}"
    have, want = path.read_text(encoding="utf-8", errors="replace"), render()
    if have == want:
        return None
    have_lines, want_lines = have.splitlines(keepends=True), want.splitlines(keepends=True)
    line = next((i for i, (a, b) in enumerate(zip(have_lines, want_lines), 1) if a != b),
                min(len(have_lines), len(want_lines)) + 1)
    return f"{path} is stale (line {line} differs from the config dataclasses); {fix}"
