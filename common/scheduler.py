"""The fixed-rate scheduler of the real-time nodes (docs/ARCHITECTURE.md, "Timing").

Absolute deadlines (``next += period``, never ``sleep(period)``): it sleeps until ``spin_ns`` before
the deadline, then spins. Every cycle's period and compute time go into a preallocated ring buffer.
A cycle that starts more than half a period after its deadline is *missed*; when a cycle overruns by
whole periods, each skipped slot is missed too and the schedule stays on its grid (no burst to catch
up). libfranka stops after 20 consecutive missed cycles; the caller treats that as fatal.
Each cycle's work is also timed on the thread's CPU clock: the largest gap between its wall time and
its CPU time (``compute_us.off_cpu_max``) is how long the process stood still, runnable or not,
in the middle of its work, which tells a stall of the machine from work that took long.
The clocks and the sleep are injectable, so tests drive it with a fake clock.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from common.errors import LocalError

SPIN_FIFO_NS = 80_000  # under SCHED_FIFO a sleep wakes within tens of us: spin less, share the CPUs


class FixedRateScheduler:
    """period_ns [ns]; capacity: cycles kept for the percentiles (counters are exact beyond it)."""

    def __init__(self, period_ns: int = 1_000_000, *, capacity: int = 600_000, spin_ns: int = 200_000,
                 clock: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep,
                 cpu_clock: Callable[[], int] = time.thread_time_ns) -> None:
        if period_ns <= 0 or capacity <= 0 or not 0 <= spin_ns < period_ns:
            raise LocalError(f"bad scheduler settings: period_ns={period_ns}, capacity={capacity}, spin_ns={spin_ns}")
        self.period = period_ns
        self.spin = spin_ns
        self.clock = clock
        self.sleep = sleep
        self.cpu_clock = cpu_clock
        self._cpu_start = 0
        self.off_cpu_max_ns = 0  # the longest wall-minus-CPU time of one cycle's work
        self._starts = np.zeros(capacity, dtype=np.int64)
        self._compute = np.zeros(capacity, dtype=np.int64)
        self.capacity = capacity
        self.cycles = 0
        self.missed = 0
        self.consecutive_missed = 0
        self.max_consecutive_missed = 0
        self.deadline = 0
        self._start = 0

    def start(self) -> None:
        """Put the first deadline one period from now."""
        self.deadline = self.clock() + self.period

    def wait(self) -> int:
        """Block until this cycle's deadline; return the cycle's start time [ns]."""
        clock, deadline = self.clock, self.deadline
        now = clock()
        if now < deadline:
            remaining = deadline - now - self.spin
            while remaining > 0:  # a sleep may return early (a select-based one does on a packet)
                self.sleep(remaining * 1e-9)
                remaining = deadline - clock() - self.spin
            while clock() < deadline:
                pass
            now = clock()
        # late when called, or woken late (a sleep that overshot): either way the same rule
        late = now - deadline
        skipped = late // self.period  # whole slots that passed without a cycle
        missed_now = skipped + (1 if late - skipped * self.period > self.period // 2 else 0)
        deadline += skipped * self.period
        if missed_now:
            self.missed += missed_now
            self.consecutive_missed += missed_now
            self.max_consecutive_missed = max(self.max_consecutive_missed, self.consecutive_missed)
        else:
            self.consecutive_missed = 0
        self.deadline = deadline + self.period
        self._start = now
        self._starts[self.cycles % self.capacity] = now
        self._cpu_start = self.cpu_clock()
        return now

    def nudge(self, delta_ns: int, limit_ns: int = 20_000) -> int:
        """Shift the schedule by ``delta_ns`` (clamped to ±``limit_ns``): phase locking; returns the shift."""
        delta = max(-limit_ns, min(limit_ns, int(delta_ns)))
        self.deadline += delta
        return delta

    def done(self) -> None:
        """Mark the end of this cycle's work (its compute time)."""
        wall = self.clock() - self._start
        off_cpu = wall - (self.cpu_clock() - self._cpu_start)
        if off_cpu > self.off_cpu_max_ns:
            self.off_cpu_max_ns = off_cpu
        self._compute[self.cycles % self.capacity] = wall
        self.cycles += 1

    def stats(self) -> dict:
        """``loop`` figures of a node summary: period error and compute time [us], misses."""
        n = min(self.cycles, self.capacity)
        order = np.arange(self.cycles - n, self.cycles) % self.capacity
        starts = self._starts[order]
        err = np.abs(np.diff(starts) - self.period) / 1e3 if n > 1 else np.zeros(1)
        comp = self._compute[order] / 1e3 if n else np.zeros(1)
        return {
            "cycles": self.cycles,
            "period_error_us": {"p50": float(np.percentile(err, 50)), "p99": float(np.percentile(err, 99)),
                                "p999": float(np.percentile(err, 99.9)), "max": float(err.max())},
            "compute_us": {"p50": float(np.percentile(comp, 50)), "p99": float(np.percentile(comp, 99)),
                           "max": float(comp.max()), "off_cpu_max": self.off_cpu_max_ns / 1e3},
            "missed_deadlines": self.missed,
            "max_consecutive_missed": self.max_consecutive_missed,
        }
