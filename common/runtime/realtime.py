"""Real-time scheduling for the node processes, where the OS allows it (docs/ARCHITECTURE.md, "Timing").

SCHED_FIFO keeps a 1 kHz loop ahead of ordinary processes on a busy machine; the loops sleep most of
each period, and Linux's RT throttling keeps a share of the CPU for everything else. Where the call is
not permitted (no root, no CAP_SYS_NICE, a container), it falls back quietly and says so.
"""

from __future__ import annotations

import gc
import os


def try_realtime(priority: int | None = 50, cpu: int | None = None) -> dict:
    """Ask for SCHED_FIFO at ``priority`` (None: leave the policy) and pin to ``cpu`` (None: no pinning).

    Returns what took effect, for the node's summary.
    """
    got: dict = {"policy": "SCHED_OTHER", "priority": 0, "cpu": None}
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            got.update(policy="SCHED_FIFO", priority=priority)
        except (OSError, AttributeError) as exc:
            got["policy_note"] = f"SCHED_FIFO not permitted ({type(exc).__name__}: {exc}); running as SCHED_OTHER"
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            got["cpu"] = cpu
        except (OSError, AttributeError) as exc:
            got["cpu_note"] = f"pinning to CPU {cpu} not possible ({exc})"
    return got


def enter_loop(sched, rt_priority: int | None, cpu: int | None) -> dict:
    """Prepare a process for its 1 kHz loop: real-time policy where permitted (then a shorter spin,
    since a SCHED_FIFO sleep wakes within tens of us), and no collector pauses: start-up objects are
    frozen and the collector is off, as the loop makes no reference cycles. Undo with :func:`leave_loop`."""
    from common.runtime.scheduler import SPIN_FIFO_NS

    got = try_realtime(rt_priority, cpu)
    if got["policy"] == "SCHED_FIFO":
        sched.spin = SPIN_FIFO_NS
    gc.collect()
    gc.freeze()
    gc.disable()
    return got


def leave_loop() -> None:
    gc.enable()
