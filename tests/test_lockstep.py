"""The paper's planar example (Fig. 5) end to end in lockstep, and the run log and summary files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from common.config.load import load_scenario
from common.runtime.runlog import FIELDS, load
from tdpa.lockstep import simulate

REQUIRED = ["scenario", "variant", "seed", "steps", "sim_time_s", "wall_s", "realtime_factor",
            "final_error_m", "rms_error_m", "final_drift_rad", "max_drift_rad", "alpha_max", "beta_max",
            "energy_obs_min_J", "shortage_J", "passivity_ok", "stable", "packets"]


@pytest.fixture(scope="module")
def fig5() -> dict[str, dict]:
    return {v: simulate(load_scenario("planar-fig5", variant=v)).summary for v in ("baseline", "modified")}


def test_baseline_drifts_and_fails_to_regulate(fig5) -> None:
    s = fig5["baseline"]
    assert s["stable"] and s["passivity_ok"]
    assert s["final_error_m"] > 0.03  # several centimetres, Fig. 5a
    assert s["final_drift_rad"] > 0.05


def test_modified_regulates_with_a_milder_pc(fig5) -> None:
    s, b = fig5["modified"], fig5["baseline"]
    assert s["stable"] and s["passivity_ok"]
    assert s["final_error_m"] < 0.005
    assert s["final_drift_rad"] < 1e-3
    assert s["beta_max"] * 5 <= b["beta_max"]


def test_no_tdpa_is_reported_unstable() -> None:
    s = simulate(load_scenario("planar-fig5", variant="no-tdpa")).summary
    assert not s["stable"] and "joint speed" in s["diverged"]
    assert not s["passivity_ok"] and s["steps"] < 10_000


def test_no_tdpa_instability_is_the_delay_not_the_threshold() -> None:
    # without delay the same loop regulates ...
    s = simulate(load_scenario("planar-fig5", variant="no-tdpa",
                               overrides=["netem.up.delay_ms=0", "netem.down.delay_ms=0"])).summary
    assert s["stable"] and s["final_error_m"] < 0.005
    # ... and with it, lifting the speed threshold shows a loop that never settles
    s = simulate(load_scenario("planar-fig5", variant="no-tdpa",
                               overrides=["robot.max_joint_speed_rad_s=1e6", "scenario.duration_s=5"])).summary
    assert s["steps"] == 5000 and s["final_error_m"] > 0.05 and s["energy_obs_min_J"] < -100


def test_position_drift_method_regulates_too() -> None:
    s = simulate(load_scenario("planar-fig5", overrides=["tdpa.energy.drift=position"])).summary
    assert s["stable"] and s["passivity_ok"] and s["final_error_m"] < 0.005


def test_summary_and_log_files(tmp_path) -> None:
    sc = load_scenario("planar-fig5", overrides=["scenario.duration_s=1.0", "netem.up.loss_pct=10",
                                                "netem.down.jitter_ms=5", "netem.down.order=reorder"], seed=3)
    result = simulate(sc, out_dir=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(REQUIRED) <= set(summary)
    p = summary["packets"]
    assert set(p) >= {"sent", "delivered", "lost", "stale", "malformed"}
    # the robot sends every step; the cloud from the first state it receives (50 ms delay) on
    assert p["up"]["sent"] == 1000 and 940 <= p["down"]["sent"] <= 950
    assert p["sent"] == p["up"]["sent"] + p["down"]["sent"]
    assert p["up"]["lost"] > 50 and p["down"]["stale"] > 0
    assert p["malformed"] == 0
    log = load(tmp_path)
    assert set(log) == set(FIELDS) and len(log["t"]) == summary["steps"] == 1000
    assert log["q_r"].shape == (1000, 2) and log["x_r"].shape == (1000, 3)
    # the scalar block is stored in the right columns: E_obs is the sum of its terms
    e_obs = log["E1_in"] - log["E1_out"] + log["E1_diss"] + log["E2_in"] - log["E2_out"] + log["E2_diss"]
    np.testing.assert_allclose(log["E_obs"], e_obs, atol=1e-12)
    np.testing.assert_allclose(log["t"], np.arange(1000) * 1e-3)
    assert summary["beta_max"] == pytest.approx(log["beta"].max())
    assert result.summary["final_error_m"] == pytest.approx(np.linalg.norm(log["x_ref"][-1] - log["x_r"][-1]))


def test_order_keeping_link_delivers_nothing_stale() -> None:
    sc = load_scenario("planar-fig5", overrides=["scenario.duration_s=1.0", "netem.down.jitter_ms=5"])
    assert simulate(sc).summary["packets"]["down"]["stale"] == 0  # order "keep" is the default


def test_deterministic_for_a_seed_and_different_across_seeds() -> None:
    def run(seed: int) -> dict:
        sc = load_scenario("planar-fig5", overrides=["scenario.duration_s=0.5", "netem.up.jitter_ms=10",
                                                    "netem.up.loss_pct=20"], seed=seed)
        s = simulate(sc).summary
        return {k: s[k] for k in ("final_error_m", "beta_max", "packets")}

    assert run(1) == run(1)
    assert run(1) != run(2)


def test_bare_loop_without_the_run_log_runs_the_same_physics() -> None:
    sc = load_scenario("planar-fig5", overrides=["scenario.duration_s=0.5"])
    full, bare = simulate(sc), simulate(sc, record=False)
    assert bare.summary["steps"] == full.summary["steps"] == 500
    assert "passivity_ok" not in bare.summary and "final_error_m" not in bare.summary
    assert bare.summary["packets"] == full.summary["packets"]
    assert bare.summary["robot"] == full.summary["robot"] and bare.summary["cloud"] == full.summary["cloud"]


@pytest.mark.parametrize("variant", ["baseline", "modified"])
def test_fr3_under_a_replayed_time_varying_delay_stays_stable_and_passive(tmp_path, variant) -> None:
    trace = tmp_path / "trace.csv"
    # one-way delay jumping between 20 and 150 ms every 150 ms, with a lost stretch
    rows = ["time_s,delay_ms,lost"] + [f"{0.15 * i:.2f},{150 if i % 2 else 20},{1 if i == 7 else 0}"
                                       for i in range(20)]
    trace.write_text("\n".join(rows) + "\n")
    sc = load_scenario("fr3-circle", variant=variant, overrides=[
        "scenario.duration_s=2.5", "scenario.evaluation_start_s=0.5", f"netem.up.trace_csv='{trace}'",
        f"netem.down.trace_csv='{trace}'", "netem.up.trace_repeat=true", "netem.down.trace_repeat=true"])
    s = simulate(sc).summary
    assert s["stable"] and s["passivity_ok"]
    assert s["packets"]["up"]["lost"] > 100  # the trace's lost stretch and the preset's 3 %


@pytest.mark.parametrize("variant", ["baseline", "modified"])
def test_planar_under_the_sharply_varying_delay_is_stable_and_passive(variant) -> None:
    s = simulate(load_scenario("planar-sharp", variant=variant, overrides=["scenario.duration_s=10"])).summary
    assert s["stable"] and s["passivity_ok"]
