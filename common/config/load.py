"""Loading a scenario from a TOML file or a bundled preset (``configs/``).

Layering: file -> variant (``no-tdpa`` | ``baseline`` | ``modified``) -> ``--set KEY=VALUE`` overrides
-> ``--seed``. An explicit variant (``--variant``) sets its [tdpa] switches (with ``tdpa.energy.shortage``)
over the file's; the file's own top-level ``variant`` only fills the switches its [tdpa] leaves out.
"""

from __future__ import annotations

import dataclasses
import difflib
from importlib.util import find_spec
from pathlib import Path
import tomllib

from common.errors import ConfigError, EnvironmentFailure
from common.config.build import _coerce, _has, _set, build, parse_override
from common.config.fields import choice
from common.config.scenario import Scenario
from common.config.tdpa import VARIANT_SETTINGS, VARIANTS


def presets_dir() -> Path:
    """The bundled scenario presets (the ``configs`` package data)."""
    spec = find_spec("configs")
    if spec is None or not spec.submodule_search_locations:
        raise EnvironmentFailure("the configs package is not installed; no bundled presets")
    return Path(next(iter(spec.submodule_search_locations)))


def preset_names() -> list[str]:
    return sorted(p.stem for p in presets_dir().glob("*.toml"))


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
    scenario = resolve_scheme(dataclasses.replace(build(Scenario, tree), source=str(path)))
    scenario.check_models()
    return scenario


def resolve_scheme(scenario: Scenario) -> Scenario:
    """``scenario`` with its selected channel scheme's config resolved against it, if the scheme asks
    (``resolved(scenario)``: the wave scheme's joint inertias for ``impedance = auto``, the setpoint scheme's
    model and controller)."""
    own = scenario.tdpa.own
    resolve = getattr(own, "resolved", None)
    if resolve is None:
        return scenario
    own = resolve(scenario)
    params = tuple((name, own if name == scenario.tdpa.scheme else cfg) for name, cfg in scenario.tdpa.params)
    return dataclasses.replace(scenario, tdpa=dataclasses.replace(scenario.tdpa, params=params))
