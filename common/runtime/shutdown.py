"""Clean shutdown on SIGINT and SIGTERM: the loop polls a flag and finishes its log and summary."""

from __future__ import annotations

import signal


class StopFlag:
    """Set by SIGINT or SIGTERM once :meth:`install` ran; ``reason`` names the signal."""

    def __init__(self) -> None:
        self.reason = ""

    def __call__(self) -> bool:
        return bool(self.reason)

    def install(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame) -> None:
        self.reason = signal.Signals(signum).name
