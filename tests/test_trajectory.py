"""Quintic segments and the blend profile (common/control/trajectory.py): exact ends, the minimum-jerk peak speed,
a monotone blend with flat ends, and the argument checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from common.control.trajectory import Quintic, blend_weight
from common.errors import LocalError

_value = st.floats(min_value=-2.0, max_value=2.0)


@settings(max_examples=100, deadline=None)
@given(st.lists(_value, min_size=6, max_size=6), st.floats(min_value=0.5, max_value=5.0))
def test_both_ends_hold_exactly(ends: list[float], T: float) -> None:
    q0, dq0, ddq0, q1, dq1, ddq1 = (np.array([v, -v]) for v in ends)
    seg = Quintic(q0, q1, T, dq0=dq0, ddq0=ddq0, dq1=dq1, ddq1=ddq1)
    for got, want in zip(seg.at(0.0) + seg.at(T), (q0, dq0, ddq0, q1, dq1, ddq1), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_the_velocity_and_acceleration_are_the_derivatives() -> None:
    seg = Quintic(np.array([0.1, 0.5]), np.array([-0.4, 1.0]), 2.0, dq0=np.array([0.3, 0.0]),
                  ddq1=np.array([0.0, -1.0]))
    h = 1e-6
    for t in (0.3, 1.0, 1.7):
        (qm, dqm, _), (_, dq, ddq), (qp, dqp, _) = seg.at(t - h), seg.at(t), seg.at(t + h)
        np.testing.assert_allclose(dq, (qp - qm) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(ddq, (dqp - dqm) / (2 * h), atol=1e-7)


def test_minimum_jerk_peaks_at_1_875_times_the_mean_speed() -> None:
    dq_total, T = np.array([0.8, -0.2]), 1.5
    seg = Quintic(np.zeros(2), dq_total, T)
    speeds = np.array([seg.at(t)[1] for t in np.linspace(0.0, T, 3001)])
    np.testing.assert_allclose(np.abs(speeds).max(axis=0), 1.875 * np.abs(dq_total) / T, rtol=1e-9)
    np.testing.assert_allclose(seg.at(T / 2)[1], 1.875 * dq_total / T, rtol=1e-12)


def test_outside_the_segment_time_is_clamped() -> None:
    seg = Quintic(np.zeros(1), np.ones(1), 1.0, dq1=np.array([2.0]))
    assert [float(x[0]) for x in seg.at(-1.0)] == [0.0, 0.0, 0.0]
    assert [float(x[0]) for x in seg.at(5.0)] == [float(x[0]) for x in seg.at(1.0)]


def test_the_blend_falls_from_1_to_0_monotonically_with_flat_ends() -> None:
    T = 0.4
    assert blend_weight(0.0, T) == (1.0, 0.0, 0.0)
    assert blend_weight(T, T) == (0.0, 0.0, 0.0)
    assert blend_weight(-1.0, T) == (1.0, 0.0, 0.0) and blend_weight(2 * T, T) == (0.0, 0.0, 0.0)
    t = np.linspace(0.0, T, 4001)
    sigma, d_sigma, dd_sigma = blend_weight(t, T)
    assert np.all(np.diff(sigma) < 0) and np.all(d_sigma <= 0)
    assert blend_weight(T / 2, T)[0] == pytest.approx(0.5, abs=1e-15)
    np.testing.assert_allclose(d_sigma[1:-1], np.gradient(sigma, t)[1:-1], atol=1e-5)
    np.testing.assert_allclose(dd_sigma[1:-1], np.gradient(d_sigma, t)[1:-1], atol=1e-2)


def test_bad_arguments() -> None:
    with pytest.raises(LocalError, match="duration > 0"):
        Quintic(np.zeros(2), np.ones(2), 0.0)
    with pytest.raises(LocalError, match="duration > 0"):
        Quintic(np.zeros(2), np.ones(2), -1.0)
    with pytest.raises(LocalError, match="q1 must have the shape"):
        Quintic(np.zeros(2), np.ones(3), 1.0)
    with pytest.raises(LocalError, match="dq0 must have the shape"):
        Quintic(np.zeros(2), np.ones(2), 1.0, dq0=np.zeros(1))
    with pytest.raises(LocalError, match=r"shape \(n,\)"):
        Quintic(np.zeros((2, 2)), np.ones((2, 2)), 1.0)
    with pytest.raises(LocalError, match="duration > 0"):
        blend_weight(0.1, 0.0)


# --- Ramp: a position channel's weight turning on or off at a mode switch ---

from common.control.trajectory import Ramp  # noqa: E402


def _steps_to_target(ramp: Ramp, limit: int = 100_000) -> tuple[int, list[float]]:
    values = []
    while ramp.value != ramp.target and len(values) < limit:
        values.append(ramp.step())
    return len(values), values


@pytest.mark.parametrize("ts, ramp_s, steps", [(0.001, 0.1, 100), (0.001, 0.5, 500), (0.002, 0.3, 150),
                                               (0.001, 0.001, 1), (0.001, 0.7, 700), (0.001, 1.0, 1000)])
def test_a_ramp_reaches_its_target_in_ramp_s_over_ts_steps(ts: float, ramp_s: float, steps: int) -> None:
    ramp = Ramp(ts, ramp_s)
    assert ramp.value == 0.0 and ramp.step() == 0.0  # at its target: it stays
    ramp.target = 1.0
    n, values = _steps_to_target(ramp)
    assert n == steps and values[-1] == 1.0
    assert ramp.step() == 1.0  # and stays there
    ramp.target = 0.0
    assert _steps_to_target(ramp)[0] == steps and ramp.value == 0.0


def test_a_300_ms_ramp_at_1_ms_takes_300_steps() -> None:  # the default teleop.channel_ramp_s
    ramp = Ramp(0.001, 0.3)
    ramp.target = 1.0
    assert _steps_to_target(ramp)[0] == 300


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([0.0005, 0.001, 0.002]), st.integers(0, 2000), st.floats(0.0, 1.0), st.sampled_from([0.0, 1.0]))
def test_a_ramp_moves_at_its_rate_and_never_overshoots(ts: float, periods: int, start: float, target: float) -> None:
    # the channel's targets are off (0) and on (1); from anywhere in [0, 1]
    ramp_s = periods * ts
    ramp = Ramp(ts, ramp_s, start)
    assert ramp.value == start
    ramp.target = target
    rate = ts / ramp_s if ramp_s > 0 else 1.0
    n, values = _steps_to_target(ramp, limit=periods + 2)
    assert values == [] or values[-1] == target  # it arrives exactly
    # ceil(distance / rate) steps: the last takes what is left, up to 1e-9 of the rate more, so the rounding
    # of whole steps (test_a_300_ms_ramp_at_1_ms_takes_300_steps) cannot add one; within 2e-9 of a whole
    # number either count is right, the rounding of the sum deciding
    k = abs(target - start) / rate
    assert n == 0 if start == target else n in {max(1, math.ceil(k - 2e-9)), max(1, math.ceil(k - 5e-10))}
    if start == 1.0 - target:
        assert n == max(1, periods)  # a full swing takes ramp_s / ts steps exactly (ramp_s = 0: one)
    lo, hi = min(start, target), max(start, target)
    steps = np.abs(np.diff([start, *values]))
    assert all(lo <= v <= hi for v in values)  # never past the target
    assert np.all(np.diff([start, *values]) * np.sign(target - start) >= 0)  # monotone toward the target
    if n:  # each step at the rate; the last what is left: more than nothing, at most 1e-9 of the rate over
        np.testing.assert_allclose(steps[:-1], rate, rtol=1e-12, atol=0)
        assert 0 < steps[-1] <= rate * (1 + 1e-9)


def test_a_zero_ramp_jumps_at_once() -> None:
    ramp = Ramp(0.001, 0.0)
    ramp.target = 1.0
    assert ramp.step() == 1.0
    ramp.target = 0.0
    assert ramp.step() == 0.0
    on = Ramp(0.001, 0.0, 1.0)
    assert on.value == on.target == 1.0 and on.step() == 1.0


def test_a_ramp_reversed_midway_turns_back_without_a_jump() -> None:
    ramp = Ramp(0.001, 0.1)
    ramp.target = 1.0
    for _ in range(40):
        ramp.step()
    assert ramp.value == pytest.approx(0.4, abs=1e-12)
    ramp.target = 0.0
    assert ramp.step() == pytest.approx(0.39, abs=1e-12)
    n, _ = _steps_to_target(ramp)
    assert n == 39 and ramp.value == 0.0
