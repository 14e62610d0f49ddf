"""The Fourier excitation (common/control/excitation.py): its start, its bounds, its derivatives, its period."""

from __future__ import annotations

import numpy as np
import pytest

from common.control.excitation import FourierExcitation
from common.errors import LocalError

Q0 = np.array([0.6, -1.2])


def _run(ex: FourierExcitation, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q, dq, ddq = zip(*(ex.at(float(ti)) for ti in t))
    return np.array(q), np.array(dq), np.array(ddq)


def test_it_starts_at_rest_and_keeps_its_bounds() -> None:
    ex = FourierExcitation(Q0, harmonics=5, period_s=10.0, amplitude_rad=[0.4, 0.3], max_speed_rad_s=1.0, seed=3)
    q, dq, ddq = _run(ex, np.arange(0.0, 12.0, 2e-3))
    assert np.array_equal(q[0], Q0) and np.allclose(dq[0], 0.0) and np.allclose(ddq[0], 0.0)
    # the bounds are taken on a grid of 2048 samples a period: met to 1e-5
    assert np.all(np.abs(q - Q0) <= np.array([0.4, 0.3]) * (1 + 1e-5))  # the fade only shrinks the motion
    assert np.abs(dq[1000:]).max() <= 1.0 + 1e-5  # after the fade, the speed bound
    # one of the bounds is met: the scaling used the tighter one per joint
    assert np.any(np.isclose(np.abs(q[1000:] - Q0).max(axis=0), [0.4, 0.3], rtol=1e-2)
                  | np.isclose(np.abs(dq[1000:]).max(axis=0), 1.0, rtol=1e-2))


def test_its_velocity_and_acceleration_are_the_derivatives() -> None:
    ex = FourierExcitation(Q0, harmonics=4, period_s=5.0, seed=1, fade_s=0.5)
    t = np.arange(0.0, 1.5, 1e-4)
    q, dq, ddq = _run(ex, t)
    assert np.abs(np.gradient(q, t, axis=0) - dq)[5:-5].max() < 1e-4
    assert np.abs(np.gradient(dq, t, axis=0) - ddq)[5:-5].max() < 1e-3


def test_after_the_fade_it_repeats_every_period_and_a_seed_repeats_it() -> None:
    ex = FourierExcitation(Q0, period_s=4.0, seed=7)
    assert np.allclose(ex.at(2.0)[0], ex.at(6.0)[0]) and np.allclose(ex.at(2.0)[1], ex.at(10.0)[1])
    assert np.array_equal(FourierExcitation(Q0, seed=7).a, FourierExcitation(Q0, seed=7).a)
    assert not np.array_equal(FourierExcitation(Q0, seed=8).a, FourierExcitation(Q0, seed=7).a)


@pytest.mark.parametrize("kwargs", [{"harmonics": 0}, {"period_s": 0.0}, {"amplitude_rad": 0.0}, {"fade_s": -1.0}])
def test_bad_settings_are_refused(kwargs) -> None:
    with pytest.raises(LocalError):
        FourierExcitation(Q0, **kwargs)
