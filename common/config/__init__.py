"""Typed scenario configuration, loaded from TOML files (bundled presets live in ``configs/``).

Every section is a frozen dataclass validated at construction. Unknown keys are rejected with a
close-match suggestion, bad values with the valid choices. All of it raises ``ConfigError``.
Each key's unit, valid values and meaning sit in its field's metadata (``fields.doc``), which
``tdpa config-doc`` renders as docs/CONFIG.md. The plugins own their keys: a channel scheme's are its
config dataclass in ``[tdpa.<scheme>]`` (common/channel/), a controller's the rest of ``[controller]``
(common/control/controller.py); the sections holding them build them from the live registries (``from_table``).

* ``fields``: each key's documentation (``doc``) and the value checks (``choice``, ``positive``);
* ``build``: the TOML coercer and builder, and the ``--set`` overrides;
* ``tdpa``: the [tdpa] section, the variants and the schemes;
* ``netem``: the [netem] section, one LinkSection per direction;
* ``faults``: the [[faults]] tables;
* ``scenario``: the [scenario], [robot], [controller] and [reference] sections, and the whole Scenario;
* ``load``: presets and ``load_scenario`` (file -> variant -> overrides -> seed);
* ``doc``: docs/CONFIG.md, rendered from the fields' metadata.
"""
