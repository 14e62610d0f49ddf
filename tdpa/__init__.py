"""Orchestration above the four packages: the ``tdpa`` CLI and the lockstep simulator."""
