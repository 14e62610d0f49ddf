"""Where a sweep runs (tdpa/executors.py): a Dask cluster of 2 worker processes gives the rows this machine's
processes give, and --resume after a killed sweep runs only the runs it had not finished."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time


from common.errors import EnvironmentFailure
import tdpa.executors
import tdpa.sweep
from tdpa.cli import main

ARGS = ["sweep", "planar-fig5", "--rtt-ms", "0,100,200", "--variants", "modified", "--seeds", "2",
        "--set", "scenario.duration_s=0.5", "--set", "scenario.evaluation_start_s=0.1"]
TIMING = {"realtime_factor"}  # the machine's speed, not the run's: the one column that differs


def _rows(out) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING}
            for r in json.loads((out / "sweep.json").read_text())["rows"]]


def test_a_dask_cluster_of_two_worker_processes_gives_the_local_rows_and_gathers_the_logs(runner, tmp_path) -> None:
    from distributed import LocalCluster

    local = runner.invoke(main, [*ARGS, "--jobs", "1", "--out", str(tmp_path / "local")])
    assert local.exit_code == 0, local.output
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = runner.invoke(main, [*ARGS, "--executor", "dask", "--scheduler", cluster.scheduler_address,
                                    "--keep-logs", "--gather", "--out", str(tmp_path / "dask")])
        assert dask.exit_code == 0, dask.output
        workers = set(cluster.scheduler_info["workers"])
    assert len(workers) == 2
    assert _rows(tmp_path / "dask") == _rows(tmp_path / "local") and len(_rows(tmp_path / "local")) == 6
    gathered = sorted(p.name for p in (tmp_path / "dask" / "runs").iterdir())
    assert len(gathered) == 6 and all((tmp_path / "dask" / "runs" / g / "summary.json").is_file() for g in gathered)


def test_resume_after_a_killed_sweep_runs_only_the_missing_runs(runner, tmp_path, monkeypatch) -> None:
    out = tmp_path / "sweep"
    long = ["sweep", "planar-fig5", "--rtt-ms", "0,100,200", "--variants", "modified", "--seeds", "3",
            "--set", "scenario.duration_s=2.0", "--set", "scenario.evaluation_start_s=0.1", "--jobs", "1",
            "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "tdpa", *long], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows_dir, deadline = out / "rows", time.monotonic() + 120
    while not (rows_dir.is_dir() and any(rows_dir.glob("*.json"))):
        assert proc.poll() is None and time.monotonic() < deadline, "the sweep ended before any row"
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {p.name: p.stat().st_mtime_ns for p in rows_dir.glob("*.json")}
    assert 1 <= len(done) < 9, done  # killed part-way: the rest is missing

    ran = []
    real = tdpa.sweep.run_one
    monkeypatch.setattr(tdpa.sweep, "run_one", lambda spec, runs_dir=None: ran.append(spec.name) or real(spec, runs_dir))
    resumed = runner.invoke(main, [*long, "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert f"resuming: {len(done)} of 9 runs already done, {9 - len(done)} to run" in resumed.output
    assert len(ran) == 9 - len(done) and not {f"{n}.json" for n in ran} & set(done)
    assert {p.name: p.stat().st_mtime_ns for p in rows_dir.glob("*.json") if p.name in done} == done
    again = runner.invoke(main, [*long[:-2], "--out", str(tmp_path / "whole")])
    assert again.exit_code == 0 and _rows(out) == _rows(tmp_path / "whole")
    # another configuration is another run: a changed key runs everything again
    ran.clear()
    changed = runner.invoke(main, [*long, "--resume", "--set", "tdpa.energy.eta=0.5"])
    assert changed.exit_code == 0 and len(ran) == 9


def test_a_bad_executor_combination_or_an_unreachable_scheduler_is_one_line(runner, tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(tdpa.executors, "CONNECT_TIMEOUT_S", 0.5)
    for extra, why in ((["--executor", "dask"], "needs --scheduler ADDRESS"),
                       (["--scheduler", "tcp://127.0.0.1:1"], "give it with --executor dask"),
                       (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler")):
        res = runner.invoke(main, [*ARGS, *extra, "--out", str(tmp_path / "x")])
        assert res.exit_code == 2, (extra, res.output)
        errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
        assert len(errors) == 1 and why in errors[0] and "Traceback" not in res.output


def test_workers_without_the_project_are_named() -> None:
    """A worker that cannot import the project is named before any task goes out (here: a module no worker has)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster.scheduler_address, set_as_default=False) as client:
        tdpa.executors.check_workers(client, tdpa.executors.PROJECT_MODULE)  # the project is there: no error
        workers = sorted(cluster.scheduler_info["workers"])
        try:
            tdpa.executors.check_workers(client, "tdpa_no_such_module")
        except EnvironmentFailure as exc:
            message = str(exc)
        else:
            raise AssertionError("no error for workers without the module")
    assert message.startswith("2 of 2 Dask workers cannot import tdpa_no_such_module")
    assert all(w in message for w in workers) and "ModuleNotFoundError" in message
