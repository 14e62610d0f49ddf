"""tdpa bench: realtime's floor and ratios, control's cases; keys, counts and arithmetic, never timing values."""

from __future__ import annotations

import json

import pytest

from tdpa.bench import combine_floors, control_bench, floor_bracket, vs_floor


def _loop(cycles: int, p99: float, p999: float, missed: int, longest: int) -> dict:
    return {"cycles": cycles, "period_error_us": {"p50": 1.0, "p99": p99, "p999": p999, "max": 2 * p999},
            "missed_deadlines": missed, "max_consecutive_missed": longest}


def _bracket(cycles: int, p99: float, missed: int, longest: int, stolen: float, gap_ms: float) -> dict:
    loop = {**_loop(cycles, p99, 2 * p99, missed, longest), "late_share": missed / cycles,
            "success_rate": 1 - missed / cycles}
    return {"loop": loop, "spin": {"spun_s": 5.0, "gap_threshold_us": 20.0, "stolen_share": stolen, "gaps": 10,
                                   "longest_gap_ms": gap_ms}}


def test_floors_combine_and_nodes_are_ratios_of_them() -> None:
    floor = combine_floors(_bracket(1000, 100.0, 10, 2, 0.01, 3.0), _bracket(3000, 300.0, 10, 5, 0.03, 1.0))
    assert floor["loop"]["cycles"] == 4000 and floor["loop"]["missed_deadlines"] == 20
    assert floor["loop"]["period_error_us"]["p99"] == pytest.approx(200.0)  # the brackets' mean
    assert floor["loop"]["max_consecutive_missed"] == 5
    assert floor["loop"]["success_rate"] == pytest.approx(1 - 20 / 4000)  # pooled over the cycles
    assert floor["spin"]["stolen_share"] == pytest.approx(0.02) and floor["spin"]["gaps"] == 20
    assert floor["spin"]["longest_gap_ms"] == 3.0

    r = vs_floor(_loop(2000, 400.0, 1200.0, 40, 7), floor["loop"], success=0.99)
    assert r["p99_x_floor"] == pytest.approx(2.0) and r["p999_x_floor"] == pytest.approx(3.0)
    assert r["missed_share_x_floor"] == pytest.approx((40 / 2000) / (20 / 4000)) and not r["floor_missed_assumed"]
    assert (r["longest_run"], r["floor_longest_run"]) == (7, 5)
    assert r["success_x_floor"] == pytest.approx(0.99 / (1 - 20 / 4000))
    assert "success_rate" not in vs_floor(_loop(2000, 400.0, 1200.0, 40, 7), floor["loop"])


def test_a_zero_floor_gives_no_ratio_or_one_assumed_miss() -> None:
    floor = {**_loop(1000, 0.0, 0.0, 0, 0), "success_rate": 1.0}
    r = vs_floor(_loop(1000, 50.0, 80.0, 3, 1), floor)
    assert r["p99_x_floor"] is None and r["p999_x_floor"] is None
    assert r["floor_missed_assumed"] and r["missed_share_x_floor"] == pytest.approx(3.0)


def test_floor_bracket_runs_a_loop_and_a_spin_in_a_child() -> None:
    b = floor_bracket(0.3, 0.2, rt_priority=None)
    lp, sp = b["loop"], b["spin"]
    assert lp["cycles"] == 300 and 0 <= lp["missed_deadlines"] and 0 <= lp["late_share"] <= 1
    assert {"p50", "p99", "p999", "max"} <= lp["period_error_us"].keys()
    assert 1 - lp["success_rate"] <= lp["late_share"] + 1e-9 and lp["realtime"]["policy"] == "SCHED_OTHER"
    assert {"spun_s", "stolen_share", "gaps", "longest_gap_ms", "gap_threshold_us"} <= sp.keys()
    assert sp["spun_s"] >= 0.2 and 0 <= sp["stolen_share"] <= 1


def test_the_control_bench_times_each_tracker_and_observer_of_both_arms(tmp_path) -> None:
    """Behaviour only (what it times and writes), never how fast: the machine's timing is not ours."""
    report = control_bench(repeat=1, out=tmp_path, calls=20)
    data = json.loads((tmp_path / "control.json").read_text(encoding="utf-8"))
    assert set(data["arms"]) == {"planar-teleop", "fr3-teleop"}
    for arm in data["arms"].values():
        assert set(arm) == {"tracker computed_torque", "tracker nftsm", "slave observer (rbd)", "master observer (rbd)",
                            "master law nftsm"}
        assert all(case["us_median"] > 0 and case["ref_units_median"] > 0 for case in arm.values())
    assert report.endswith(f"wrote {tmp_path / 'control.json'}")
