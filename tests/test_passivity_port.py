"""PO/PC by hand on short sequences (ts = 0.5 s keeps the arithmetic exact), both port kinds."""

from __future__ import annotations

import numpy as np
import pytest

from common.errors import LocalError
from common.passivity_port import PassivityPort

TS = 0.5


def a(*x: float) -> np.ndarray:
    return np.array(x, dtype=float)


def test_impedance_dissipates_exactly_the_deficit() -> None:
    port = PassivityPort("impedance", TS)
    # robot moves along the torque: p1 = v·f = 1*(-2) = -2 W -> E_out = 1 J, W = 0 - 1 = -1 J
    out = port.step(a(1.0), a(-2.0))
    assert port.e_out == 1.0 and port.e_in == 0.0
    assert port.coef == pytest.approx(2.0)  # alpha = -W / (ts |v|^2) = 1 / 0.5
    np.testing.assert_allclose(out, a(0.0))  # f_hat = f + alpha v = -2 + 2
    assert port.e_diss == pytest.approx(1.0) and port.w == pytest.approx(0.0)


def test_impedance_uses_peer_energy_and_running_max() -> None:
    port = PassivityPort("impedance", TS)
    port.receive_peer_energy(3.0)
    port.receive_peer_energy(2.0)  # older, smaller: ignored
    assert port.e_peer == 3.0
    out = port.step(a(1.0, 0.0), a(-2.0, 5.0))  # p = -2 -> E_out = 1, W = 3 - 1 = 2 >= 0
    np.testing.assert_array_equal(out, a(-2.0, 5.0))
    assert port.coef == 0.0 and port.w == pytest.approx(2.0)
    out = port.step(a(2.0, 0.0), a(-4.0, 0.0))  # p = -8 -> E_out = 5, W = 3 - 5 = -2
    assert port.coef == pytest.approx(2.0 / (TS * 4.0))
    np.testing.assert_allclose(out, a(-4.0 + 1.0 * 2.0, 0.0))
    assert port.w == pytest.approx(0.0) and port.coef_max == pytest.approx(1.0)


def test_energy_in_is_cumulative_and_separate_from_out() -> None:
    port = PassivityPort("impedance", TS)
    port.step(a(1.0), a(3.0))  # p = 3 -> E_in = 1.5
    port.step(a(-1.0), a(3.0))  # p = -3 -> E_out = 1.5, W = 0 - 1.5 -> alpha
    assert port.e_in == pytest.approx(1.5) and port.e_out == pytest.approx(1.5)
    assert port.energy == pytest.approx(1.5 - 1.5 + 1.5)


def test_admittance_modifies_the_flow_and_gates_on_effort() -> None:
    port = PassivityPort("admittance", TS)
    port.step(a(1.0, 0.0), a(1.0, 1.0))  # p = 1 -> E_in = 0.5
    assert port.e_in == pytest.approx(0.5)
    out = port.step(a(-1.0, 0.0), a(1.0, 1.0))  # p = -1 -> E_out = 0.5, W = -0.5
    assert port.coef == pytest.approx(0.5 / (TS * 2.0))  # beta = -W / (ts |f|^2)
    np.testing.assert_allclose(out, a(-1.0 + 0.5, 0.5))  # v_hat = v + beta f
    assert port.e_diss == pytest.approx(0.5)


def test_shortage_credit_relaxes_the_pc() -> None:
    port = PassivityPort("admittance", TS)
    port.add_shortage(0.6)
    out = port.step(a(-1.0), a(1.0))  # E_out = 0.5, W = -0.5 + 0.6 = 0.1 >= 0
    np.testing.assert_array_equal(out, a(-1.0))
    assert port.coef == 0.0 and port.w == pytest.approx(0.1)


def test_epsilon_gate_blocks_division_and_records_the_residual() -> None:
    port = PassivityPort("impedance", TS, epsilon=1e-12)
    out = port.step(a(1e-7), a(-1.0))  # |v|^2 = 1e-14 <= eps: no alpha, W stays negative
    np.testing.assert_array_equal(out, a(-1.0))
    assert port.coef == 0.0 and port.gated_steps == 1
    assert port.w == pytest.approx(-0.5e-7) and port.w_min == port.w
    assert port.gated_deficit_max == pytest.approx(0.5e-7) and port.w_min_acting == 0.0  # the gate's, not the PC's
    # the next ungated step repairs the whole cumulative deficit
    port.step(a(1.0), a(0.0))
    assert port.coef > 0.0 and port.w == pytest.approx(0.0, abs=1e-15)
    adm = PassivityPort("admittance", TS, epsilon=1e-12)
    adm.step(a(-1.0), a(1e-7))  # gate on |f|^2 for the admittance port
    assert adm.gated_steps == 1 and adm.coef == 0.0


def test_disabled_port_observes_but_never_acts() -> None:
    port = PassivityPort("impedance", TS, enabled=False)
    out = port.step(a(1.0), a(-2.0))
    np.testing.assert_array_equal(out, a(-2.0))
    assert port.coef == 0.0 and port.w == -1.0 and port.w_min == -1.0 and port.active_steps == 0
    assert port.w_min_acting == -1.0  # nothing gated it: a disabled port's deficit counts


def test_reset_zeroes_every_energy() -> None:
    port = PassivityPort("impedance", TS)
    port.receive_peer_energy(2.0)
    port.add_shortage(1.0)
    port.step(a(1.0), a(-9.0))
    port.reset()
    assert (port.e_in, port.e_out, port.e_diss, port.e_peer, port.shortage, port.coef_max) == (0, 0, 0, 0, 0, 0)


@pytest.mark.parametrize("kwargs, message", [
    ({"kind": "impedence", "ts_s": 0.001}, "not one of"),
    ({"kind": "impedance", "ts_s": 0.0}, "ts_s must be > 0"),
    ({"kind": "impedance", "ts_s": 0.001, "epsilon": -1.0}, "epsilon"),
])
def test_construction_is_validated(kwargs, message) -> None:
    with pytest.raises(LocalError, match=message):
        PassivityPort(**kwargs)
