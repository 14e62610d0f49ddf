"""The run log on disk: one .npy per field, appended in chunks from a bounded window, readable after
a clean end, a kill -9 or a failed write, and numpy's own format throughout."""

from __future__ import annotations

import os
import resource
import subprocess
import sys

import numpy as np
import pytest

from common.config.load import load_scenario
from common.errors import ConfigError, LocalError
from common.runtime.recorder import LogOptions, Recorder
from common.runtime.records import FIELDS, LATER_FIELDS, PlantRecord
from common.runtime.runlog import LOG_DIR, ColumnWriter, load, rows_of
from tdpa.lockstep import simulate


def _plant(k: int) -> PlantRecord:
    return PlantRecord(np.array([k, -k], dtype=float), np.zeros(2), np.full(2, 0.5 * k), np.array([k, 1.0, 2.0]),
                       float(k), np.full(2, 0.25 * k), np.zeros(2), np.zeros(2))


def _record(recorder: Recorder, rows: range) -> None:
    for k in rows:
        recorder.row(k * 1e-3, 10.0 + k * 1e-3, _plant(k))
        recorder.due()


@pytest.mark.parametrize("chunk, window", [(1, 1), (3, 7), (10, 10), (5, 16)])
def test_every_row_reaches_the_disk_through_a_small_window(tmp_path, chunk: int, window: int) -> None:
    rec = Recorder(2, folder=tmp_path, options=LogOptions(chunk_rows=chunk), window=window)
    _record(rec, range(1003))
    rec.close()
    log = load(tmp_path)
    assert rows_of(tmp_path) == len(log["t"]) == 1003 and set(log) == set(FIELDS)
    np.testing.assert_array_equal(log["q_r"][:, 0], np.arange(1003))
    np.testing.assert_array_equal(log["x_r"][:, 0], np.arange(1003))
    assert np.isnan(log["q_c"]).all()  # a field no record of this node fills
    assert rec.log.arrays["t"].shape == (window,)  # the memory it held: the window, not the run
    # numpy's own .npy files: any tool opens one field alone
    np.testing.assert_array_equal(np.load(tmp_path / LOG_DIR / "f_contact.npy"), np.arange(1003.0))


def test_every_nth_row_with_log_every(tmp_path) -> None:
    rec = Recorder(2, folder=tmp_path, options=LogOptions(every=10, chunk_rows=4))
    _record(rec, range(95))
    rec.close()
    np.testing.assert_array_equal(load(tmp_path)["f_contact"], np.arange(0, 95, 10))


def test_a_killed_writer_leaves_every_appended_row(tmp_path) -> None:
    rec = Recorder(2, folder=tmp_path, options=LogOptions(chunk_rows=100))
    _record(rec, range(2550))  # no close(): as after kill -9, 2500 rows appended, 50 in the window
    log = load(tmp_path)
    assert len(log["t"]) == 2500
    np.testing.assert_array_equal(log["q_r"][2499], (2499, -2499))


def test_a_kill_between_two_fields_appends_keeps_the_rows_every_field_holds(tmp_path) -> None:
    writer = ColumnWriter(tmp_path, 2)
    writer.append({name: [np.zeros((10, *shape))] for name, shape in writer.shapes.items()})
    np.save(tmp_path / "q_r.npy", np.zeros((14, 2)))  # one file four rows ahead, as a kill mid-append leaves it
    assert len(load(tmp_path)["q_r"]) == 10


def test_a_size_limit_stops_the_log_not_the_run(tmp_path) -> None:
    row_bytes = 8 * sum(int(np.prod([2 if d == "n" else d for d in shape])) for shape in FIELDS.values())
    rec = Recorder(2, folder=tmp_path, options=LogOptions(chunk_rows=10, max_bytes=40 * row_bytes))
    _record(rec, range(100))
    rec.close()
    assert "limit" in rec.failed and rec.on_disk == 40 and len(load(tmp_path)["t"]) == 40


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="needs RLIMIT_FSIZE")
def test_a_failed_write_leaves_a_readable_log_and_says_why(tmp_path) -> None:
    """A file-size limit makes the kernel refuse the write, as a full disk does (EFBIG for ENOSPC)."""
    code = f"""
import resource, signal, sys
sys.path[:0] = {sys.path!r}
import numpy as np
from common.runtime.recorder import LogOptions, Recorder
from common.runtime.records import PlantRecord
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
rec = Recorder(2, folder={str(tmp_path)!r}, options=LogOptions(chunk_rows=50))
for k in range(5000):
    rec.row(k * 1e-3, 0.0, PlantRecord(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(3), float(k), *[np.zeros(2)] * 3))
    rec.due()
rec.close()
print(rec.on_disk, rec.failed)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    rows, reason = res.stdout.split(" ", 1)
    assert "writing the log failed" in reason and "goes on" in reason
    log = load(tmp_path)
    assert 0 < len(log["t"]) == int(rows) < 5000
    np.testing.assert_array_equal(log["f_contact"], np.arange(int(rows)))


def test_a_streamed_lockstep_run_logs_the_rows_it_keeps_in_memory(tmp_path) -> None:
    sc = load_scenario("planar-fig5", overrides=["scenario.duration_s=0.6", "netem.up.delay_ms=30"])
    memory = simulate(sc)
    streamed = simulate(sc, out_dir=tmp_path, log=LogOptions(chunk_rows=7))
    assert streamed.summary["steps"] == len(load(tmp_path)["t"]) == 600
    for name, values in memory.arrays.items():
        assert np.array_equal(values, streamed.arrays[name], equal_nan=True), name
    keys = set(memory.summary) - {"wall_s", "realtime_factor"}
    assert {k: memory.summary[k] for k in keys} == {k: streamed.summary[k] for k in keys}


def test_an_in_memory_recorder_refuses_more_rows_than_it_holds() -> None:
    rec = Recorder(2, capacity=3)
    _record(rec, range(3))
    with pytest.raises(LocalError, match="holds 3 rows"):
        rec.row(0.0, 0.0, _plant(0))


def _corrupt_paths(tmp_path) -> list:
    """Logs that are torn, altered or not ours, each as a path ``load`` is given."""
    np.savez(tmp_path / "good.npz", **{name: np.zeros(3) for name in FIELDS})
    whole = (tmp_path / "good.npz").read_bytes()
    files = {"random.npz": os.urandom(2000), "torn.npz": whole[: len(whole) // 2],
             "altered.npz": whole[:200] + bytes(len(whole) - 400) + whole[-200:], "text.txt": b"hello"}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    np.savez(tmp_path / "foreign.npz", x=np.zeros(3))
    (tmp_path / "empty-folder").mkdir()
    torn = tmp_path / "torn-run"  # a run folder whose q_r.npy lost its header
    rec = Recorder(2, folder=torn)
    rec.close()
    (torn / LOG_DIR / "q_r.npy").write_bytes(os.urandom(50))
    partial = tmp_path / "partial-run"  # a run folder with a field missing
    rec = Recorder(2, folder=partial)
    rec.close()
    (partial / LOG_DIR / "W2.npy").unlink()
    return [tmp_path / n for n in [*files, "foreign.npz", "empty-folder", "missing.npz"]] + [torn, partial]


def test_a_corrupt_or_foreign_log_is_a_config_error_naming_the_file(tmp_path) -> None:
    for path in _corrupt_paths(tmp_path):
        with pytest.raises(ConfigError) as err:
            load(path)
        assert str(path) in str(err.value) and "\n" not in str(err.value), (path, err.value)


def test_a_log_npz_of_an_earlier_version_is_still_read(tmp_path) -> None:
    # without the fields added since (LATER_FIELDS), which read as NaN
    np.savez(tmp_path / "log.npz", **{name: np.arange(4.0) for name in FIELDS if name not in LATER_FIELDS})
    assert len(load(tmp_path)["t"]) == 4 and len(load(tmp_path / "log.npz")["W1"]) == 4
    assert np.isnan(load(tmp_path)["tau_applied"]).all()
