"""The run log streamed while a node runs: what a killed process leaves is readable, to the last flush."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from common.errors import ConfigError
from common.runlog import PART_FORMAT, SCALARS, LogStream, RunLog, load


def _fill(log: RunLog, rows: range) -> None:
    for k in rows:
        log.scalars[k] = np.arange(len(SCALARS)) + k
        log.arrays["q_r"][k] = k * np.ones(log.n_dof)
        log.arrays["x_c"][k] = (k, -k, 0.5)
        log.steps = k + 1


def test_a_killed_node_leaves_every_flushed_row(tmp_path) -> None:
    log = RunLog(5000, 7)
    stream = LogStream(log, tmp_path / "log.part", flush_every=1000)
    for k in range(2500):
        _fill(log, range(k, k + 1))
        stream.due()
    # no close(): as after kill -9; the rows up to the last flush are on disk
    part = load(tmp_path)  # a run folder without log.npz: the streamed part
    assert len(part["t"]) == 2000
    np.testing.assert_array_equal(part["q_r"][1999], 1999 * np.ones(7))
    np.testing.assert_array_equal(part["x_c"][5], (5, -5, 0.5))
    for i, name in enumerate(SCALARS):
        np.testing.assert_array_equal(part[name], np.arange(2000) + i)


def test_a_chunk_cut_short_is_ignored_and_close_removes_the_part(tmp_path) -> None:
    log = RunLog(100, 2)
    stream = LogStream(log, tmp_path / "log.part", flush_every=10)
    _fill(log, range(25))
    stream.flush()
    size = (tmp_path / "log.part").stat().st_size
    _fill(log, range(25, 40))
    stream.flush()
    with (tmp_path / "log.part").open("r+b") as f:
        f.truncate(size + 100)  # a write torn by the kill
    assert len(load(tmp_path / "log.part")["t"]) == 25
    log.save(tmp_path / "log.npz")
    stream.close(remove=True)
    assert not (tmp_path / "log.part").exists() and len(load(tmp_path)["t"]) == 40


def _corrupt_files(tmp_path) -> list:
    """Logs that are torn, altered or not ours, each as a path ``load`` is given."""
    good = RunLog(50, 2)
    good.steps = 50
    good.save(tmp_path / "good.npz")
    whole = (tmp_path / "good.npz").read_bytes()
    files = {"random.part": os.urandom(2000), "no-header.part": b"no newline here",
             "foreign.part": b'{"format": "other"}\n' + bytes(64),
             "bad-fields.part": (json.dumps({"format": PART_FORMAT, "fields": {"t": ["n"]}}) + "\n").encode(),
             "random.npz": os.urandom(2000), "torn.npz": whole[: len(whole) // 2],
             "altered.npz": whole[:200] + bytes(len(whole) - 400) + whole[-200:]}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    np.savez(tmp_path / "foreign.npz", x=np.zeros(3))
    (tmp_path / "empty-folder").mkdir()
    return [tmp_path / n for n in [*files, "foreign.npz", "empty-folder", "missing.part"]]


def test_a_corrupt_or_foreign_log_is_a_config_error_naming_the_file(tmp_path) -> None:
    for path in _corrupt_files(tmp_path):
        with pytest.raises(ConfigError) as err:
            load(path)
        assert str(path) in str(err.value) and "\n" not in str(err.value), (path, err.value)
