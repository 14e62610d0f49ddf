"""Quintic segments and the blend profile (common/control/trajectory.py): exact ends, the minimum-jerk peak speed,
a monotone blend with flat ends, and the argument checks."""

from __future__ import annotations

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
