"""A node's passivity figures: which residual deficits count against its ``passivity_ok``."""

from __future__ import annotations

import numpy as np

from common.node_report import port_figures
from common.passivity_port import PassivityPort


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
