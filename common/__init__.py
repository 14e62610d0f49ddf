"""Shared pieces of tdpa-cloud: packets, TDPA ports, configuration, errors and run logs.

Imports no node: ``robot_node`` and ``cloud_node`` meet only through these types and packets. The
pieces sit in rooms, each importing only the ones listed before it:

* ``errors``, ``state_machine``, ``linalg``: the error kinds, the table-driven state machine, small solves;
* ``config.fields``: what a config dataclass is made of (each key's documentation, the value checks);
* ``control/``: the controller plugins' registry, the observer interface, the task-space references;
* ``channel/``: the channel passivation schemes (energy, wave) and their PO/PC ports;
* ``config/``: the typed scenario configuration, loaded from TOML, and its rendering as docs/CONFIG.md;
* ``wire/``: the packet codec, the authenticated envelope, the receive path, keys, UDP, the shared-config digest;
* ``runtime/``: the fixed-rate scheduler, real-time setup, shutdown, run logs, recorder, status and summaries.
"""
