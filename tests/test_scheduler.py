"""The fixed-rate scheduler on a fake clock: absolute deadlines, misses, skipped slots, statistics."""

from __future__ import annotations

import pytest

from common.errors import LocalError
from common.runtime.scheduler import FixedRateScheduler

MS = 1_000_000


class FakeClock:
    """A clock that advances only when slept on, or by ``work``; each read costs ``tick`` ns."""

    def __init__(self, tick: int = 1000) -> None:
        self.now = 0
        self.tick = tick
        self.slept: list[float] = []

    def __call__(self) -> int:
        self.now += self.tick
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += int(seconds * 1e9)


def _sched(clock: FakeClock, **kw) -> FixedRateScheduler:
    s = FixedRateScheduler(MS, spin_ns=200_000, clock=clock, sleep=clock.sleep, **kw)
    s.start()
    return s


def test_absolute_deadlines_do_not_drift_with_the_work() -> None:
    clock = FakeClock()
    s = _sched(clock)
    starts = []
    for _ in range(10):
        starts.append(s.wait())
        clock.now += 300_000  # 0.3 ms of work
        s.done()
    assert all(0 <= t - (k + 1) * MS < 10_000 for k, t in enumerate(starts))  # on the 1 ms grid
    assert all(0.49e-3 < x < 0.5e-3 for x in clock.slept[1:])  # 1 ms - 0.3 work - 0.2 spin: sleep, then spin
    st = s.stats()
    assert st["cycles"] == 10 and st["missed_deadlines"] == 0 and st["period_error_us"]["max"] < 10
    assert st["compute_us"]["p50"] == pytest.approx(301, abs=5)


def test_overruns_count_missed_slots_and_keep_the_grid() -> None:
    clock = FakeClock()
    s = _sched(clock)
    s.wait()
    clock.now += int(3.7 * MS)  # overrun: the next three deadlines pass
    s.done()
    t = s.wait()
    assert s.missed == 3 and s.max_consecutive_missed == 3  # 2 skipped slots + this cycle, 0.7 ms late
    s.done()
    t2 = s.wait()
    assert t2 % MS < 10_000 and t2 > t  # back on the grid, no burst
    assert s.consecutive_missed == 0 and s.max_consecutive_missed == 3


def test_a_slightly_late_cycle_is_not_missed() -> None:
    clock = FakeClock()
    s = _sched(clock)
    s.wait()
    clock.now += int(1.3 * MS)  # 0.3 ms late: within half a period
    s.done()
    s.wait()
    assert s.missed == 0


def test_the_statistics_cover_every_cycle_in_fixed_memory() -> None:
    """No ring buffer: the first cycle's long work stays in the percentiles after 2000 more cycles."""
    clock = FakeClock()
    s = _sched(clock)
    size = s.compute.counts.size
    for k in range(2001):
        s.wait()
        clock.now += 900_000 if k == 0 else 100_000
        s.done()
    st = s.stats()
    assert st["cycles"] == 2001 and s.compute.total == 2001 and s.period_error.total == 2000
    assert st["compute_us"]["max"] == pytest.approx(900, abs=1) and st["compute_us"]["p50"] == pytest.approx(101, abs=1)
    assert s.compute.counts.size == size


def test_bad_settings() -> None:
    with pytest.raises(LocalError, match="bad scheduler settings"):
        FixedRateScheduler(MS, spin_ns=2 * MS)


def test_time_off_the_cpu_in_the_middle_of_a_cycle_is_reported() -> None:
    clock, cpu = FakeClock(), FakeClock(tick=0)  # the wall clock's reads cost 1 us each
    s = _sched(clock, cpu_clock=cpu)
    s.wait()
    clock.now += 300_000  # work: the wall clock and the thread's CPU clock advance together
    cpu.now += 300_000
    s.done()
    s.wait()
    clock.now += 25 * MS  # a stall: 25 ms of wall time, 0.2 ms of it on the CPU
    cpu.now += 200_000
    s.done()
    st = s.stats()
    assert st["compute_us"]["max"] == pytest.approx(25_000, abs=5)
    assert st["compute_us"]["off_cpu_max"] == pytest.approx(24_800, abs=5)


def test_a_sleep_that_wakes_late_is_a_miss_too() -> None:
    """The VM may wake a sleeping loop past its deadline: a wake 0.7 ms late misses the slot, one
    2.3 ms late the two slots it slept through (the schedule stays on its grid), one 0.3 ms late misses none."""
    clock = FakeClock()
    s = _sched(clock)
    overshoot = iter([0, 700_000, 2_300_000, 300_000, 0])

    def sleep(seconds: float) -> None:
        clock.sleep(seconds)
        clock.now += next(overshoot)

    s.sleep = sleep
    first = s.deadline
    for _ in range(5):
        s.wait()
        s.done()
    assert s.missed == 1 + 2 and s.max_consecutive_missed == 3
    assert (s.deadline - first) % MS == 0  # still on the grid
