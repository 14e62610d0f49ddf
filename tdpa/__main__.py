"""``python -m tdpa``: the same as the ``tdpa`` command (the launcher starts its children this way)."""

from tdpa.cli import main

main()
