"""A node's figures: which residual deficits count against its ``passivity_ok``; the success rate in
constant memory."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from common.runtime.node_report import SuccessRate, port_figures
from common.channel.passivity_port import PassivityPort


def test_a_deficit_the_torque_limits_left_counts_and_the_gates_does_not() -> None:
    gated = PassivityPort("impedance", 0.5, epsilon=1.0)
    gated.step(np.array([0.5]), np.array([-1.0]))  # W = -0.25 J at a flow below the gate
    assert gated.gated_steps == 1 and port_figures(gated, 1)["passivity_ok"]
    limited = PassivityPort("impedance", 0.5)
    limited.step(np.array([1.0]), np.array([-2.0]), bounds=(np.array([-9.0]), np.array([-1.5])))
    figures = port_figures(limited, 1)
    assert not figures["passivity_ok"] and figures["pc_limited_steps"] == 1
    assert figures["limited_deficit_max_J"] == 0.75 and figures["w1_cut_J"] == 0.0
    clean = PassivityPort("impedance", 0.5)
    clean.step(np.array([1.0]), np.array([-2.0]))
    assert port_figures(clean, 1)["passivity_ok"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), max_size=400), st.integers(min_value=1, max_value=50))
def test_the_success_rate_is_libfrankas_over_the_whole_session(fresh: list[bool], window: int) -> None:
    """As over the whole array at once: the share of fresh cycles and the worst full window's."""
    rate = SuccessRate(window)
    for f in fresh:
        rate.add(f)
    got = rate.figures()
    f = np.asarray(fresh, dtype=float)
    if not f.size:
        assert got == {"overall": 0.0, "worst_window": 0.0, "window_cycles": window}
        return
    worst = np.convolve(f, np.ones(window), "valid").min() / window if f.size >= window else f.mean()
    assert got["overall"] == f.mean() and got["worst_window"] == worst and len(rate._ring) == window
