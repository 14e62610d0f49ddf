"""The session and safety rules under faults, on virtual time: the lockstep fault hooks (tdpa/faults.py).

Each test runs the FR3 circle through its 80 ms ± 4 ms, 3 % loss link with one fault from the
scenario's ``[[faults]]`` and asserts what the rules say, in cycles: safe mode within
``safe_after_cycles`` (20), the energies reset at a new session and kept through a lost link, the
cloud idle while the robot is lost, the new cloud resynchronised to the robot, copies and late
packets of a dead process never applied. Deterministic for a seed: no socket, no wall clock.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from common.config.faults import FaultSection
from common.config.load import load_scenario
from common.errors import ConfigError
from tdpa.lockstep import simulate

SAFE_AFTER = 20  # robot.safe_after_cycles of the preset, libfranka's limit
PORT_ENERGIES = ("E1_in", "E1_out", "E1_diss", "S1", "E2_in", "E2_out", "E2_diss", "S2")


def _run(*faults: dict, duration_s: float = 6.0, **kw):
    sc = load_scenario("fr3-circle", overrides=[f"scenario.duration_s={duration_s}", "scenario.evaluation_start_s=1"])
    return simulate(dataclasses.replace(sc, faults=tuple(FaultSection(**f) for f in faults)), **kw)


def _passive(s: dict) -> None:
    assert s["stable"] and s["passivity_ok"], (s["diverged"], s["energy_obs_min_J"])


def _events(events: list[dict]) -> list[str]:
    return [e["event"] for e in events]


def test_without_faults_the_robot_never_leaves_its_session() -> None:
    s = _run().summary
    _passive(s)
    assert s["robot"]["safe_mode"]["entered"] == 0 and s["cloud"]["robot_link"] == {"lost": 0, "new_sessions": 0,
                                                                   "idle_at_end": False, "events": []}
    assert "faults" not in s and s["final_error_m"] < 0.05


def test_cloud_killed_and_restarted_is_a_new_session_with_fresh_energies() -> None:
    run = _run({"kind": "kill", "node": "cloud", "at_s": 3.0, "restart_after_ms": 1000.0})
    s, a = run.summary, run.arrays
    _passive(s)
    sm = s["robot"]["safe_mode"]
    assert _events(sm["events"]) == ["enter", "new session", "exit"]
    enter, new, leave = sm["events"]
    # the last command of the dead cloud arrives one down-link delay after the kill; 20 cycles later: safe
    assert enter["latency_cycles"] == SAFE_AFTER and 3000 + SAFE_AFTER < enter["cycle"] < 3000 + 100 + SAFE_AFTER
    assert new["cycle"] == leave["cycle"] and new["cloud_session"] == s["faults"]["cloud_processes"][1]["session"]
    assert not sm["in_safe_mode_at_end"] and len(run.clouds) == 2 and run.robots[0].rx.session_changes == 2
    # in safe mode the robot applies only its local damping, no cloud torque
    k0, k1 = enter["cycle"] + 1, new["cycle"]
    assert np.array_equal(a["tau_r"][k0:k1], -5.0 * a["dq_r"][k0:k1])
    # both ports start the new session from zero energies (a held E_in of the dead cloud would be free energy)
    for name in PORT_ENERGIES:
        assert abs(a[name][k1]) < 1e-8, name
    assert a["E1_out"][k1 - 1] > 1.0 and a["E2_in"][k1 - 1] > 1.0
    # the new cloud starts from the robot's configuration
    assert run.clouds[1].t0_ns == 4_000_000_000 and a["drift"][k1 - 70:k1].max() < 1e-9
    assert s["final_error_m"] < 0.05  # and it tracks again


def test_robot_killed_the_cloud_idles_until_the_end() -> None:
    run = _run({"kind": "kill", "node": "robot", "at_s": 3.0})
    s = run.summary
    _passive(s)
    link = s["cloud"]["robot_link"]
    assert _events(link["events"]) == ["robot lost"] and link["events"][0]["latency_cycles"] == SAFE_AFTER
    assert link["idle_at_end"] and len(run.robots) == 1 and s["faults"]["robot_processes"][0]["cycles"] == 3000
    # the arm stands still in its brakes
    dq = run.arrays["dq_r"][3001:]
    assert np.all(dq == 0.0)


def test_robot_killed_and_restarted_the_cloud_starts_over_from_the_new_robot() -> None:
    run = _run({"kind": "kill", "node": "robot", "at_s": 3.0, "restart_after_ms": 500.0})
    s, a = run.summary, run.arrays
    _passive(s)
    link = s["cloud"]["robot_link"]
    assert _events(link["events"]) == ["robot lost", "robot back", "new session"]
    assert link["new_sessions"] == 1 and not link["idle_at_end"]
    assert link["events"][2]["robot_session"] == s["faults"]["robot_processes"][1]["session"]
    new_robot = run.robots[1]
    assert new_robot.session_cycle > 0 and new_robot.safe_mode_summary()["entered"] == 0
    k = link["events"][2]["cycle"] - 1  # the step of the new robot's first state (the cloud counts from 1)
    for name in PORT_ENERGIES:
        assert abs(a[name][k]) < 1e-8, name
    assert a["drift"][k] < 1e-9 < a["drift"][k - 1]  # q_c = q_r of the new robot
    assert s["final_error_m"] < 0.05


def test_a_cloud_that_starts_late_finds_the_robot_waiting_under_local_damping() -> None:
    run = _run({"kind": "kill", "node": "cloud", "at_s": 0.0, "restart_after_ms": 1000.0}, duration_s=4.0)
    s, a = run.summary, run.arrays
    _passive(s)
    robot = run.robots[0]
    assert robot.session_cycle > 1000 and s["robot"]["safe_mode"]["entered"] == 0 and robot.state == "active"
    assert np.array_equal(a["tau_r"][: robot.session_cycle], -5.0 * a["dq_r"][: robot.session_cycle])


def test_a_blackout_of_both_links_is_safe_mode_then_the_same_session() -> None:
    run = _run({"kind": "blackout", "link": "both", "at_s": 3.0, "duration_ms": 500.0})
    s, a = run.summary, run.arrays
    _passive(s)
    sm, link = s["robot"]["safe_mode"], s["cloud"]["robot_link"]
    assert _events(sm["events"]) == ["enter", "exit"] and sm["max_latency_cycles"] == SAFE_AFTER
    assert _events(link["events"]) == ["robot lost", "robot back"]
    assert len(run.robots) == len(run.clouds) == 1 and run.robots[0].rx.session_changes == 1
    # no new session: the energies carry on through the outage
    k = sm["events"][1]["cycle"]
    assert a["E1_out"][k] >= a["E1_out"][k - 1] > 1.0
    assert s["faults"]["up"]["blackout_lost"] > 400 and s["faults"]["down"]["blackout_lost"] > 0


def test_a_link_that_never_comes_back_leaves_the_robot_safe_and_the_cloud_idle() -> None:
    run = _run({"kind": "blackout", "link": "both", "at_s": 3.0, "duration_ms": float("inf")})
    s = run.summary
    _passive(s)
    assert s["robot"]["safe_mode"]["entered"] == 1 and s["robot"]["safe_mode"]["in_safe_mode_at_end"]
    assert s["cloud"]["robot_link"]["lost"] == 1 and s["cloud"]["robot_link"]["idle_at_end"]
    assert s["packets"]["up"]["delivered"] < 3100  # nothing after the blackout began


@pytest.mark.parametrize("node", ["robot", "cloud"])
def test_a_frozen_node_resumes_in_its_session(node: str) -> None:
    run = _run({"kind": "freeze", "node": node, "at_s": 3.0, "duration_ms": 100.0})
    s = run.summary
    _passive(s)
    processes = s["faults"][f"{node}_processes"]
    assert len(processes) == 1 and processes[0]["cycles"] == 6000 - 100  # no steps while frozen
    assert _events(s["robot"]["safe_mode"]["events"]) == ["enter", "exit"]  # no fresh command for 20 cycles
    if node == "robot":
        assert _events(s["cloud"]["robot_link"]["events"]) == ["robot lost", "robot back"]
    assert run.robots[0].rx.session_changes == run.clouds[0].rx.session_changes == 1


def test_a_burst_of_late_commands_releases_at_most_the_robots_energy_bound() -> None:
    run = _run({"kind": "burst", "link": "down", "at_s": 3.0, "duration_ms": 300.0})
    s, a = run.summary, run.arrays
    _passive(s)
    assert s["faults"]["down"]["burst_held"] > 250
    assert _events(s["robot"]["safe_mode"]["events"]) == ["enter", "exit"]
    assert np.nanmax(a["W1"]) <= 1.0 + 1e-9  # tdpa.energy.robot_w_max_J


def test_replayed_copies_are_dropped_and_change_nothing() -> None:
    clean = _run(duration_s=4.0)
    run = _run({"kind": "replay", "link": "both", "at_s": 3.0, "duration_ms": 200.0}, duration_s=4.0)
    f, p = run.summary["faults"], run.summary["packets"]
    assert f["up"]["replayed_copies"] > 150 and f["down"]["replayed_copies"] > 150
    assert p["up"]["replayed"] == f["up"]["replayed_copies"] and p["down"]["replayed"] == f["down"]["replayed_copies"]
    for name, values in clean.arrays.items():  # not one datagram applied: the same run, bit for bit
        assert np.array_equal(values, run.arrays[name], equal_nan=True), name


def test_late_packets_of_a_dead_cloud_are_refused_by_the_robot() -> None:
    """Copies of the dead cloud's commands arriving in the new session are dropped as other_session."""
    run = _run({"kind": "kill", "node": "cloud", "at_s": 2.0, "restart_after_ms": 500.0},
               {"kind": "replay", "link": "down", "at_s": 3.5, "duration_ms": 2000.0}, duration_s=4.0)
    s = run.summary
    _passive(s)
    copies, p = s["faults"]["down"]["replayed_copies"], s["packets"]["down"]
    assert p["other_session"] > 500 and p["replayed"] > 500 and p["other_session"] + p["replayed"] == copies
    assert run.robots[0].cloud_session == run.clouds[1].envelope.session


def test_faults_load_from_a_scenario_file(tmp_path) -> None:
    path = tmp_path / "outage.toml"
    path.write_text("""[scenario]\nduration_s = 2.0\n[robot]\nmodel = "planar2dof.xml"\n
[[faults]]\nkind = "blackout"\nlink = "down"\nat_s = 0.5\nduration_ms = 100.0\n""")
    sc = load_scenario(str(path))
    assert sc.faults == (FaultSection(kind="blackout", link="down", at_s=0.5, duration_ms=100.0),)
    s = simulate(sc).summary
    assert s["faults"]["applied"] == [{"kind": "blackout", "link": "down", "start_step": 500, "end_step": 600}]
    assert s["robot"]["safe_mode"]["entered"] == 1


@pytest.mark.parametrize("fault, message", [
    ({"kind": "crash", "node": "robot"}, "choose one of: kill, freeze"),
    ({"kind": "kill", "node": "robt"}, "did you mean 'robot'"),
    ({"kind": "kill", "node": "robot", "link": "up"}, "names a node, not a link"),
    ({"kind": "kill", "node": "robot", "duration_ms": 5.0}, "lasts until restart_after_ms"),
    ({"kind": "freeze", "node": "cloud"}, "duration_ms = 0.0 must be > 0"),
    ({"kind": "freeze", "node": "cloud", "duration_ms": float("inf")}, "must be > 0 and finite"),
    ({"kind": "blackout", "node": "robot", "link": "up", "duration_ms": 5.0}, "names a link, not a node"),
    ({"kind": "burst", "link": "sideways", "duration_ms": 5.0}, "choose one of: up, down, both"),
    ({"kind": "replay", "link": "up", "duration_ms": 5.0, "restart_after_ms": 1.0}, "only a kill fault restarts"),
    ({"kind": "blackout", "link": "up", "at_s": -1.0, "duration_ms": 5.0}, "at_s = -1.0 must be >= 0"),
])
def test_bad_faults_are_refused_with_the_reason(fault: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        FaultSection(**fault)
