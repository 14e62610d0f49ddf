"""The fixed-rate scheduler of the real-time nodes (docs/ARCHITECTURE.md, "Timing").

Absolute deadlines (``next += period``, never ``sleep(period)``): it sleeps until ``spin_ns`` before
the deadline, then spins. Every cycle's period error and compute time go into fixed-size histograms
(common/runtime/histogram.py), so the percentiles cover every cycle of a run of any length in constant memory.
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

from common.errors import LocalError
from common.runtime.histogram import Histogram

HISTOGRAM_BITS = 50  # values up to 2**50 ns (13 days) at 0.1 %, 340 kB a histogram
SPIN_FIFO_NS = 80_000  # under SCHED_FIFO a sleep wakes within tens of us: spin less, share the CPUs


class FixedRateScheduler:
    """period_ns [ns]: the period; spin_ns [ns]: how long before a deadline the sleep stops and the spin begins."""

    def __init__(self, period_ns: int = 1_000_000, *, spin_ns: int = 200_000,
                 clock: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep,
                 cpu_clock: Callable[[], int] = time.thread_time_ns) -> None:
        if period_ns <= 0 or not 0 <= spin_ns < period_ns:
            raise LocalError(f"bad scheduler settings: period_ns={period_ns}, spin_ns={spin_ns}")
        self.period = period_ns
        self.spin = spin_ns
        self.clock = clock
        self.sleep = sleep
        self.cpu_clock = cpu_clock
        self._cpu_start = 0
        self.off_cpu_max_ns = 0  # the longest wall-minus-CPU time of one cycle's work
        self.period_error = Histogram(max_bits=HISTOGRAM_BITS)  # |start - previous start - period| [ns]
        self.compute = Histogram(max_bits=HISTOGRAM_BITS)  # each cycle's work [ns]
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
        if self.cycles:
            self.period_error.record(abs(now - self._start - self.period))
        self._start = now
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
        self.compute.record(wall)
        self.cycles += 1

    def stats(self) -> dict:
        """``loop`` figures of a node summary over every cycle: period error and compute time [us], misses."""
        err, comp = self.period_error, self.compute
        return {
            "cycles": self.cycles,
            "period_error_us": {"p50": err.percentile(50) / 1e3, "p99": err.percentile(99) / 1e3,
                                "p999": err.percentile(99.9) / 1e3, "max": err.max / 1e3},
            "compute_us": {"p50": comp.percentile(50) / 1e3, "p99": comp.percentile(99) / 1e3,
                           "max": comp.max / 1e3, "off_cpu_max": self.off_cpu_max_ns / 1e3, "samples": comp.total},
            "missed_deadlines": self.missed,
            "max_consecutive_missed": self.max_consecutive_missed,
        }
