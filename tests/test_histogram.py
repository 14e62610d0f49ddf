"""The fixed-size histogram: exact below 2**sub_bits, 0.1 % above, any number of values in the same memory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from common.errors import LocalError
from common.runtime.histogram import Histogram


def test_small_values_are_exact() -> None:
    h = Histogram()
    for v in range(1000):
        h.record(v)
    assert h.percentile(50) == 499.0 and h.percentile(100) == 999.0 and h.max == 999 and h.mean() == 499.5


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=2**45), min_size=1, max_size=300),
       st.floats(min_value=0.0, max_value=100.0))
def test_a_percentile_is_within_a_bucket_of_the_exact_one(values: list[int], q: float) -> None:
    h = Histogram(max_bits=50)
    for v in values:
        h.record(v)
    exact = float(np.sort(values)[max(1, int(np.ceil(q / 100 * len(values)))) - 1])  # the nearest rank
    assert abs(h.percentile(q) - exact) <= max(1.0, exact * 2.0 ** -10)
    assert h.total == len(values) and h.max == max(values)


def test_the_memory_does_not_grow_with_the_values() -> None:
    h = Histogram(max_bits=50)
    size = h.counts.nbytes
    for v in np.random.default_rng(0).integers(0, 2**49, 20_000):
        h.record(int(v))
    assert h.counts.nbytes == size and h.total == 20_000


def test_values_above_the_top_are_clipped_and_counted() -> None:
    h = Histogram(sub_bits=4, max_bits=8)
    h.record(10_000)
    h.record(-5)
    assert h.clipped == 1 and h.max == 255 and h.percentile(0) == 0.0


def test_bad_settings() -> None:
    with pytest.raises(LocalError, match="sub_bits"):
        Histogram(sub_bits=12, max_bits=10)
