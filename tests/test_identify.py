"""Identification runs ([excitation], tdpa/excite_lockstep.py) and ``tdpa identify`` on their logs (tdpa/identify.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from common.config.load import load_scenario
from common.errors import ConfigError
from common.runtime.recorder import Recorder
from common.runtime.records import EXCITE_FIELDS, ExciteRecord, PlantRecord
from tdpa.cli import main
from tdpa.identify import samples_of
from tdpa.lockstep import simulate


@pytest.fixture(scope="module")
def planar_run(tmp_path_factory):
    """1.5 s of planar-excite, pushed by a known step from 1 s on, with the rigid-body observer."""
    out = tmp_path_factory.mktemp("planar-excite")
    sc = load_scenario("planar-excite", overrides=[
        "scenario.duration_s=1.5", "excitation.push='step'", "excitation.push_nm=[0.5, -0.2]",
        "excitation.push_start_s=1.0", "observer.name='disturbance'"])
    return simulate(sc, out_dir=out)


def test_an_excitation_run_logs_the_applied_torque_the_push_and_the_observer_s_estimate(planar_run) -> None:
    a, s = planar_run.arrays, planar_run.summary
    assert s["topology"] == "excite" and s["stable"] and s["contact_steps"] == 0
    assert np.array_equal(a["tau_applied"], a["tau_r"])  # the planar arm has no rate limit and stays inside its torque limits
    assert np.all(a["tau_ext_true"] == 0) and np.abs(a["q_target"] - a["q_r"]).max() < 0.05
    pushed = a["t"] >= 1.0
    assert np.allclose(a["tau_push"][pushed], [0.5, -0.2]) and not a["tau_push"][~pushed].any()
    # the rigid-body observer estimates the push (τ_push of the step before, after five time constants)
    late = a["t"] >= 1.2
    assert np.allclose(a["tau_ext_hat"][late], [0.5, -0.2], atol=0.01)
    assert np.abs(a["tau_ext_hat"][a["t"] < 1.0]).max() < 2e-3  # free motion: the model is MuJoCo's, discretised


def test_the_fr3_s_rate_limit_shows_in_the_applied_torque() -> None:
    sc = load_scenario("fr3-excite", overrides=["scenario.duration_s=0.2", "robot.rate_limit_nm_s=2"])
    a = simulate(sc).arrays
    assert not np.array_equal(a["tau_applied"], a["tau_r"])
    assert np.abs(np.diff(a["tau_applied"], axis=0)).max() <= 2 * 1e-3 + 1e-9


def test_samples_pair_each_torque_with_the_acceleration_it_produced(planar_run) -> None:
    s = samples_of([planar_run.out_dir], holdout=0.2)
    a = planar_run.arrays
    n = 2
    assert s.x.shape == (1499, 6) and s.train.sum() == 1199
    assert np.allclose(s.x[:, :n], np.diff(a["dq_r"], axis=0) / 1e-3) and np.array_equal(s.x[:, 2 * n:], a["q_r"][:-1])
    assert np.allclose(s.y, (a["tau_applied"] + a["tau_push"])[:-1])


def _log(folder, rows: int, contact_from: int) -> None:
    rec = Recorder(2, folder=folder, fields=EXCITE_FIELDS)
    z = np.zeros(2)
    for k in range(rows):
        ext = np.array([0.0, 0.3]) if k >= contact_from else z
        rec.row(k * 1e-3, k * 1e-3, PlantRecord(z, z, z, np.zeros(3), 0.0, z, ext, z), ExciteRecord(z, z, z),
                E_obs=np.nan)
        rec.due()
    rec.close()


def test_identify_refuses_a_run_with_contact_and_a_log_of_every_other_cycle(tmp_path) -> None:
    _log(tmp_path / "touch", 50, contact_from=30)
    with pytest.raises(ConfigError, match="touches its environment in 20 rows") as err:
        samples_of([tmp_path / "touch"], 0.2)
    assert "\n" not in str(err.value)
    rec = Recorder(2, folder=tmp_path / "sparse", fields=EXCITE_FIELDS)
    z = np.zeros(2)
    for k in range(0, 100, 2):
        rec.row(k * 1e-3 * (1 + (k > 50)), 0.0, PlantRecord(z, z, z, np.zeros(3), 0.0, z, z, z), ExciteRecord(z, z, z),
                E_obs=np.nan)
    rec.close()
    with pytest.raises(ConfigError, match="not one per cycle"):
        samples_of([tmp_path / "sparse"], 0.2)


def test_tdpa_identify_writes_the_model_and_its_report_and_fails_in_one_line_on_bad_input(planar_run, tmp_path) -> None:
    runner = CliRunner()
    out = tmp_path / "planar.npz"
    res = runner.invoke(main, ["identify", str(planar_run.out_dir), "--rules", "3", "--decentralize", "full",
                               "--out", str(out)])
    assert res.exit_code == 0, res.output
    report = json.loads(out.with_suffix(".report.json").read_text())
    assert report["samples"] == 1499 and len(report["nrmse_rbd"]) == 2 and report["model_sha256"]
    assert "rigid body" in res.output and "wrote" in res.output
    res = runner.invoke(main, ["plot", str(planar_run.out_dir), "--out", str(tmp_path / "excite.png")])
    assert res.exit_code == 0 and (tmp_path / "excite.png").stat().st_size > 0, res.output
    _log(tmp_path / "touch", 50, contact_from=30)
    planar = str(load_scenario("planar-excite").model_path())
    res = runner.invoke(main, ["identify", str(tmp_path / "touch"), "--model", planar, "--out", str(tmp_path / "x.npz")])
    assert res.exit_code == 2 and "touches its environment" in res.output and "Traceback" not in res.output
    # the model of this planar arm is refused when a scenario of another arm loads it
    with pytest.raises(ConfigError, match="is of 2 joints"):
        load_scenario("fr3-excite", overrides=["observer.name=disturbance", "observer.model=fuzzy",
                                               f"observer.fuzzy_model='{out}'"])
    with pytest.raises(ConfigError, match="identified on another arm"):
        load_scenario("master-excite", overrides=["observer.name=disturbance", "observer.model=fuzzy",
                                                  f"observer.fuzzy_model='{out}'"])
