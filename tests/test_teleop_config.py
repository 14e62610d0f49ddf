"""The [teleop] section (common/config/teleop.py) through the scenario loader: the tele-operation presets
load and fit their robots; a bad mode, channel, tracker key or switch order fails at load, in one line
naming what is valid."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from common.config.load import load_scenario, presets_dir
from common.config.teleop import MODES
from common.control.computed_torque import ComputedTorqueConfig
from common.control.tracker import TRACKERS, TrackerContext
from common.errors import ConfigError
from common.physics.pinocchio_model import PinocchioModel

TELEOP_PRESETS = ["planar-teleop", "planar-teleop-wall", "planar-teleop-sharp", "fr3-teleop"]


def _config_error(name: str, overrides: list[str] = (), match: str = "") -> str:
    with pytest.raises(ConfigError, match=match) as info:
        load_scenario(name, overrides=list(overrides))
    text = str(info.value)
    assert "\n" not in text
    return text


def _copy_of(tmp_path, preset: str, old: str, new: str) -> str:
    """The preset as a file of its own, with its one ``old`` replaced by ``new``."""
    text = (presets_dir() / f"{preset}.toml").read_text(encoding="utf-8")
    assert text.count(old) == 1, f"{preset}.toml has {text.count(old)} of {old!r}"
    path = tmp_path / f"{preset}-copy.toml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("name", TELEOP_PRESETS)
def test_the_teleop_presets_load_and_fit_their_robot(name: str) -> None:
    sc = load_scenario(name)
    t = sc.teleop
    assert t.enabled and t.channel == "wave" and sc.tdpa.scheme == "wave"
    times = [sw.t for sw in t.switch]
    assert times == sorted(times) and [sw.mode for sw in t.switch] == ["autonomous", "teleop"]
    assert times[-1] < sc.scenario.duration_s  # every switch happens within the run
    assert t.tracker.name == "computed_torque" and isinstance(t.tracker.params, ComputedTorqueConfig)
    # the tracker builds for the robot (its gains fit the joints) and the master has the robot's joints
    model = PinocchioModel(sc.model_path(), sc.robot.site)
    tracker = TRACKERS[t.tracker.name].build(t.tracker.params, TrackerContext(model, sc.tracker_arm(), sc.scenario.ts_s,
                                                                                np.inf))
    assert tracker.kp.shape == (model.n,)
    assert mujoco.MjModel.from_xml_path(str(sc.master_path())).nv == model.n
    for key in ("coupling_k", "coupling_b", "master_damping_nms"):
        assert t.per_joint(key, model.n).shape == (model.n,)


def test_a_scenario_without_teleop_keeps_it_off() -> None:
    assert not load_scenario("planar-fig5").teleop.enabled
    # and ignores a wave channel it does not use
    assert not load_scenario("planar-teleop", overrides=["teleop.enabled=false", "tdpa.scheme=energy"]).teleop.enabled


def test_a_switch_to_an_unknown_mode_fails_at_load_naming_the_modes(tmp_path) -> None:
    path = _copy_of(tmp_path, "planar-teleop", 'mode = "autonomous"', 'mode = "autonomus"')
    text = _config_error(path, match="mode = 'autonomus' is not valid")
    assert "did you mean 'autonomous'" in text
    assert text.endswith(f"choose one of: {', '.join(MODES)}") and set(MODES) == {"teleop", "autonomous"}


def test_a_switch_without_a_mode_fails(tmp_path) -> None:
    path = _copy_of(tmp_path, "planar-teleop", 'mode = "autonomous"', "")
    _config_error(path, match="mode = '' is not valid.*choose one of: teleop, autonomous")


def test_switch_times_that_decrease_fail(tmp_path) -> None:
    path = _copy_of(tmp_path, "planar-teleop", "t = 22.0\n", "t = 5.0\n")
    _config_error(path, match=r"switch\[1\] \(to teleop at t = 5.0 s\): times must not decrease")
    # equal times are not a decrease; a negative time is refused as such
    assert len(load_scenario(_copy_of(tmp_path, "planar-teleop", "t = 22.0\n", "t = 10.0\n")).teleop.switch) == 2
    _config_error(_copy_of(tmp_path, "planar-teleop", "t = 10.0\n", "t = -1.0\n"), match="t = -1.0 must be >= 0")


def test_a_wave_channel_needs_the_wave_scheme() -> None:
    _config_error("planar-teleop", ["tdpa.scheme=energy"],
                  match="teleop.channel = 'wave' needs tdpa.scheme = 'wave', got 'energy'")
    # the raw-positions ablation has no wave: any scheme
    sc = load_scenario("planar-teleop", overrides=["teleop.channel=raw-positions", "tdpa.scheme=energy"])
    assert sc.teleop.channel == "raw-positions"
    _config_error("planar-teleop", ["teleop.channel=waves"],
                  match="did you mean 'wave'.*choose one of: wave, raw-positions")


def test_an_unknown_tracker_key_fails_naming_the_valid_keys() -> None:
    text = _config_error("planar-teleop", ["teleop.tracker.kq=[1.0]"], match="unknown key 'teleop.tracker.kq'")
    for key in ("teleop.tracker.name", "teleop.tracker.kp", "teleop.tracker.kd"):
        assert key in text
    _config_error("planar-teleop", ["teleop.tracker.name=pid"], match="choose one of: computed_torque")
    _config_error("planar-teleop", ["teleop.tracker.kp=[-1.0]"], match="must be one or more values > 0 and finite")


def test_the_tracker_keys_reach_the_tracker() -> None:
    sc = load_scenario("planar-teleop", overrides=["teleop.tracker.computed_torque.kp=[100.0, 225.0]",
                                                   "teleop.tracker.computed_torque.kd=[20.0]"])
    assert sc.teleop.tracker.params == ComputedTorqueConfig(kp=(100.0, 225.0), kd=(20.0,))
    model = PinocchioModel(sc.model_path(), sc.robot.site)
    tracker = TRACKERS["computed_torque"].build(sc.teleop.tracker.params, TrackerContext(model, None, sc.scenario.ts_s,
                                                                                          np.inf))
    assert tracker.kp.tolist() == [100.0, 225.0] and tracker.kd.tolist() == [20.0, 20.0]


@pytest.mark.parametrize("override, message", [
    ("teleop.position_channel=rol", "did you mean 'role'.*choose one of: role, both, off"),
    ("teleop.replay_start=nearst", "did you mean 'nearest'.*choose one of: approach, blend, nearest"),
    ("teleop.on_link_loss=stop", "choose one of: hold, continue, safe"),
    ("teleop.replay_torque=ff", "choose one of: none, feedforward"),
    ("teleop.replay_blend_s=0", "replay_blend_s = 0.0 must be > 0"),
    ("teleop.replay_approach_s=-1", "replay_approach_s = -1.0 must be > 0"),
    ("teleop.channel_ramp_s=-0.1", "channel_ramp_s = -0.1 must be >= 0"),
    ("teleop.coupling_k=[]", "coupling_k needs 1 value or one per joint"),
    ("teleop.master_damping_nms=[0.0]", "master_damping_nms = 0.0 must be > 0"),
    ("teleop.swich=[]", "did you mean 'teleop.switch'"),
])
def test_bad_teleop_values_name_the_key_and_the_choices(override: str, message: str) -> None:
    _config_error("planar-teleop", [override], match=message)


def test_a_keyframe_the_model_lacks_is_refused_naming_its_keyframes() -> None:
    from operator_node.station import OperatorStation
    from common.wire.envelope import lockstep_security

    sc = load_scenario("planar-teleop", overrides=["teleop.master_keyframe=hom"])
    with pytest.raises(ConfigError, match="teleop.master_keyframe = 'hom' is not a keyframe of the model; its keyframes: home"):
        OperatorStation(sc, lockstep_security(0), session=2)


def test_the_cloud_node_and_the_operator_refuse_each_others_topology(tmp_path) -> None:
    from click.testing import CliRunner

    from tdpa.cli import main

    node = ["--bind", "127.0.0.1:1", "--peer", "127.0.0.1:2", "--out", str(tmp_path / "n"), "--insecure", "--no-rt"]
    for args, said in ((["cloud", "planar-teleop"], "is a tele-operation"),
                       (["operator", "run", "planar-fig5"], "is not a tele-operation")):
        res = CliRunner().invoke(main, [*args, *node])
        lines = [line for line in res.stderr.splitlines() if not line.startswith("warning:")]
        assert res.exit_code != 0 and len(lines) == 1 and said in lines[0], res.stderr


def test_operator_switch_refuses_what_is_not_an_operator_in_one_line() -> None:
    import json
    import socket
    import threading

    from click.testing import CliRunner

    from tdpa.cli import main

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]

    def answer() -> None:  # something that answers ok, but not as an operator node does
        _, sender = sock.recvfrom(256)
        sock.sendto(json.dumps({"ok": True}).encode(), sender)

    thread = threading.Thread(target=answer)
    thread.start()
    res = CliRunner().invoke(main, ["operator", "switch", "--control", f"127.0.0.1:{port}", "autonomous"])
    thread.join(timeout=10)
    sock.close()
    assert res.exit_code != 0 and "is not an operator node" in res.output and "Traceback" not in res.output
