"""The slave's recording and its autonomous replay (common/control/replay.py): the rows round trip through
a file, a file of another robot or period is refused in one line, and every replay start meets the slave
where it is, runs continuously into the (smoothed) recording, and after its last sample comes to rest along
a quintic over STOP_S and holds there."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from common.control.replay import RECORDING_FILE, STOP_S, Recording, Replay
from common.control.trajectory import Quintic
from common.errors import ConfigError, EnvironmentFailure, LocalError

TS = 0.001
ROWS = 1500  # 1.5 s of tele-operation
STARTS = ("approach", "blend", "nearest")
APPROACH_S, BLEND_S, SMOOTH_S = 0.4, 0.3, 0.02
STOP = int(round(STOP_S / TS))  # periods of the stop after the recording's last sample
RUN = int(round(APPROACH_S / TS)) + ROWS + STOP + 200  # periods a replay is run: past its stop, into "done"


def _motion(rows: int = ROWS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth two-joint motion (q [rad], dq [rad/s], tau_int [N·m]), each shape (rows, 2)."""
    t = np.arange(rows) * TS
    q = np.stack([0.6 + 0.3 * np.sin(np.pi * t), -1.2 + 0.2 * np.sin(2 * np.pi * t + 0.3)], axis=1)
    tau = np.stack([np.cos(t), np.sin(t)], axis=1)
    return q, np.gradient(q, TS, axis=0), tau


def _recording(rows: int = ROWS) -> Recording:
    rec = Recording(2, TS)
    for row in zip(*_motion(rows)):
        rec.add(*row)
    return rec


REC = _recording()
Q_REC = REC.arrays()[0]


def _start(start: str) -> tuple[np.ndarray, np.ndarray]:
    """The slave's (q0, dq0) at the switch: off the recording's start (nearest: off its middle)."""
    base = Q_REC[700] if start == "nearest" else Q_REC[0]
    return base + np.array([0.12, -0.09]), np.array([0.3, -0.2])


def _replay(start: str, rec: Recording = REC, **kw) -> Replay:
    q0, dq0 = _start(start)
    args = {"start": start, "approach_s": APPROACH_S, "blend_s": BLEND_S, "smooth_s": SMOOTH_S, **kw}
    return Replay(rec, q0, dq0, **args)


def _run(rep: Replay, periods: int) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The state before each period and the targets (q, dq, ddq, tau) of ``periods`` periods, stacked."""
    states, out = [], []
    for _ in range(periods):
        states.append(rep.state)
        out.append(rep.next())
    q, dq, ddq, tau = (np.array(x) for x in zip(*out))
    return states, q, dq, ddq, tau


# --- Recording ---

def test_a_recording_keeps_its_rows_as_it_grows() -> None:
    q, dq, tau = _motion(9000)  # past its first capacity (4096 rows) twice
    rec = Recording(2, TS)
    assert [a.shape for a in rec.arrays()] == [(0, 2)] * 3
    early = None
    for i, row in enumerate(zip(q, dq, tau)):
        rec.add(*row)
        if i == 4000:
            early = [a.copy() for a in rec.arrays()]
    assert rec.rows == 9000
    for got, want in zip(rec.arrays(), (q, dq, tau), strict=True):
        assert np.array_equal(got, want)
    for got, want in zip(early, (q, dq, tau), strict=True):  # what was read before it grew still holds
        assert np.array_equal(got, want[:4001])


def test_a_recording_copies_what_it_is_given() -> None:
    rec = Recording(2, TS)
    q = np.array([1.0, 2.0])
    rec.add(q, q, q)
    q[:] = 9.0  # the caller reuses its buffer
    assert np.array_equal(rec.arrays()[0], [[1.0, 2.0]])


def test_save_then_load_round_trips(tmp_path) -> None:
    path = REC.save(tmp_path / "run" / RECORDING_FILE)  # the folder is made
    assert path.is_file()
    back = Recording.load(path, 2, TS)
    assert (back.n, back.ts, back.rows) == (2, TS, ROWS)
    for got, want in zip(back.arrays(), REC.arrays(), strict=True):
        assert np.array_equal(got, want)


def _one_line_config_error(path, n: int, ts: float, match: str) -> str:
    with pytest.raises(ConfigError, match=match) as info:
        Recording.load(path, n, ts)
    text = str(info.value)
    assert "\n" not in text and str(path) in text
    return text


def test_a_recording_of_another_robot_or_period_is_refused_in_one_line(tmp_path) -> None:
    path = REC.save(tmp_path / RECORDING_FILE)
    text = _one_line_config_error(path, 7, TS, "joints")
    assert "2 joints" in text and "has 7" in text
    text = _one_line_config_error(path, 2, 0.002, "ts")
    assert "0.001" in text and "0.002" in text


def test_an_empty_recording_file_is_refused(tmp_path) -> None:
    path = Recording(2, TS).save(tmp_path / RECORDING_FILE)
    _one_line_config_error(path, 2, TS, "holds no samples")


def test_files_that_are_no_recording_are_refused(tmp_path) -> None:
    text = tmp_path / "notes.npz"
    text.write_text("not a recording\n")
    _one_line_config_error(text, 2, TS, "is not a recording")
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))  # an npz without the recording's arrays
    _one_line_config_error(other, 2, TS, "is not a recording")
    _one_line_config_error(tmp_path / "missing.npz", 2, TS, "is not a recording")
    flat = tmp_path / "flat.npz"
    np.savez(flat, q=np.zeros(4), dq=np.zeros(4), tau_int=np.zeros(4), ts_s=TS)  # not rows of joints
    _one_line_config_error(flat, 2, TS, "joints")


@pytest.mark.parametrize("kind", ["npy", "empty", "truncated", "ts_array"])
def test_other_broken_files_are_refused_as_config_errors(tmp_path, kind) -> None:
    path = tmp_path / "bad.npz"
    if kind == "npy":
        path = tmp_path / "bad.npy"
        np.save(path, np.zeros((3, 2)))  # np.load gives an ndarray, not an npz archive
    elif kind == "empty":
        path.write_bytes(b"")  # np.load: EOFError
    elif kind == "truncated":
        data = REC.save(tmp_path / RECORDING_FILE).read_bytes()
        path.write_bytes(data[: len(data) // 2])  # zipfile.BadZipFile
    else:  # ts_s not a scalar: float() raises TypeError
        np.savez(path, q=np.zeros((3, 2)), dq=np.zeros((3, 2)), tau_int=np.zeros((3, 2)), ts_s=np.zeros(2))
    _one_line_config_error(path, 2, TS, "not a recording")


def test_a_recording_that_cannot_be_written_is_an_environment_failure(tmp_path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(EnvironmentFailure, match="cannot write the recording"):
        REC.save(tmp_path / "file" / RECORDING_FILE)


# --- Replay ---

@pytest.mark.parametrize("start", STARTS)
def test_the_first_target_is_where_the_slave_is(start: str) -> None:
    q0, dq0 = _start(start)
    q, dq, _, _ = _replay(start).next()
    np.testing.assert_allclose(q, q0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dq, dq0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("start", STARTS)
def test_the_target_is_continuous_and_its_velocity_is_its_derivative(start: str) -> None:
    rep = _replay(start)
    q0, _ = _start(start)
    assert np.abs(q0 - Q_REC[rep.j0]).max() > 0.1  # the slave is well off the recording: a jump would show
    states, q, dq, _, _ = _run(rep, RUN)
    assert np.abs(np.diff(q, axis=0)).max() < 0.01  # [rad] per 1 ms period
    active = states.index("done")  # through the recording and its stop, up to the hold at rest
    central = (q[2:active] - q[:active - 2]) / (2 * TS)
    np.testing.assert_allclose(central, dq[1:active - 1], rtol=0, atol=0.02)


@pytest.mark.parametrize("start", STARTS)
def test_after_the_start_the_target_is_the_smoothed_recording(start: str) -> None:
    rep = _replay(start)
    states, q, dq, ddq, tau = _run(rep, RUN)
    lead = int(round(APPROACH_S / TS)) if start == "approach" else 0
    settle = lead if start == "approach" else int(round(BLEND_S / TS))  # periods until the start is over
    end = lead + len(rep.q) - rep.j0  # the period after the recording's last sample: its stop begins
    assert settle < end and "done" not in states[:end]
    j = rep.j0 + np.arange(settle, end) - lead  # the recording's sample of each period
    assert np.array_equal(q[settle:end], rep.q[j])
    assert np.array_equal(dq[settle:end], rep.dq[j])
    assert np.array_equal(tau[lead:end], REC.arrays()[2][rep.j0 + np.arange(lead, end) - lead])
    assert not tau[end:].any()  # the stop and the hold carry no recorded torque
    # while the start runs, the target is not yet the recording (the test above would see a no-op start)
    early = np.arange(1, settle // 2)
    recorded = rep.q[0] if start == "approach" else rep.q[rep.j0 + early]
    assert np.abs(q[early] - recorded).max() > 1e-3


@pytest.mark.parametrize("start", STARTS)
def test_the_acceleration_is_the_velocitys_change_over_the_coming_period(start: str) -> None:
    _, q, dq, ddq, _ = _run(_replay(start), RUN)  # the stop and the hold included
    np.testing.assert_allclose(ddq[:-1], np.diff(dq, axis=0) / TS, rtol=1e-9, atol=1e-9)
    assert np.abs(ddq[:200]).max() > 0.1  # not a zero feed-forward


@pytest.mark.parametrize("start", STARTS)
def test_the_states_and_the_hold_at_the_end(start: str) -> None:
    rep = _replay(start)
    states, q, dq, ddq, tau = _run(rep, RUN)
    runs = [(s, len(list(g))) for s, g in itertools.groupby(states)]
    replayed = ROWS - rep.j0 + STOP  # the recording from j0, then its stop
    if start == "approach":
        lead = int(round(APPROACH_S / TS))
        assert runs == [("approach", lead), ("replay", replayed), ("done", RUN - lead - replayed)]
    else:
        assert runs == [("replay", replayed), ("done", RUN - replayed)]
    done = states.index("done")
    # held where the stop ends: the last sample plus its velocity over half of STOP_S
    rest = rep.q[-1] + rep.dq[-1] * (STOP_S / 2)
    assert np.abs(rest - rep.q[-1]).max() > 0.1  # the recording ends in motion: the hold is not its last sample
    assert np.array_equal(q[done:], np.broadcast_to(q[done], q[done:].shape))
    np.testing.assert_allclose(q[done], rest, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dq[done:], 0.0, rtol=0, atol=1e-12)
    assert not ddq[done:].any() and not tau[done:].any()
    assert np.abs(q[done] - q[done - 1]).max() < 1e-6  # the hold starts where the stop came to rest
    assert rep.state == "done"


@pytest.mark.parametrize("start", STARTS)
def test_a_recording_that_ends_in_motion_comes_to_rest_along_a_quintic(start: str) -> None:
    rep = _replay(start)
    v = rep.dq[-1]
    assert np.abs(v).max() > 1.0  # the motion ends with joint 2 at about -1.2 rad/s
    states, q, dq, _, tau = _run(rep, RUN)
    lead = int(round(APPROACH_S / TS)) if start == "approach" else 0
    last = lead + len(rep.q) - 1 - rep.j0  # the period of the recording's last sample (the blend is over)
    assert np.array_equal(q[last], rep.q[-1]) and np.array_equal(dq[last], v)
    # from (q[-1], dq[-1]) at rest after STOP_S, q[-1] + dq[-1] STOP_S / 2 on, with flat ends (a quintic)
    stop = Quintic(rep.q[-1], rep.q[-1] + v * (STOP_S / 2), STOP_S, dq0=v)
    for i in range(STOP + 1):
        want_q, want_dq, _ = stop.at(i * TS)
        np.testing.assert_allclose(q[last + i], want_q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dq[last + i], want_dq, rtol=0, atol=1e-12)
    seg = dq[last:last + STOP + 1]
    assert np.all(seg * np.sign(v) >= -1e-12)  # it slows down without turning back ...
    assert np.all(np.diff(np.abs(seg), axis=0) <= 1e-12)  # ... monotonically
    np.testing.assert_allclose(seg[-1], 0.0, rtol=0, atol=1e-12)
    assert set(states[last:last + STOP + 1]) == {"replay"} and states[last + STOP + 1] == "done"
    assert not tau[last + 1:].any()


def test_nearest_starts_from_the_sample_nearest_the_slave() -> None:
    q0, _ = _start("nearest")
    rep = _replay("nearest")
    dist = np.linalg.norm(rep.q - q0, axis=1)
    assert rep.j0 == int(np.argmin(dist)) and 400 < rep.j0 < 1000
    assert _replay("blend").j0 == 0 and _replay("approach").j0 == 0


@pytest.mark.parametrize("start", STARTS)
def test_a_replay_that_does_not_advance_waits_at_rest(start: str) -> None:
    rep = _replay(start)
    for _ in range(150):  # into the approach or the blend
        rep.next()
    for _phase in range(2):  # in the approach or blend, then in the recording proper
        k, state = rep.k, rep.state
        held = [rep.next(advance=False) for _ in range(5)]
        assert rep.k == k and rep.state == state
        q_next, _, _, _ = rep.next()  # the target the replay then resumes with
        assert rep.k == k + 1
        for q, dq, ddq, _ in held:
            assert np.array_equal(q, q_next) and not dq.any() and not ddq.any()
        for _ in range(500):  # into the recording proper (nearest: before its end)
            rep.next()


def test_no_smoothing_replays_the_recording_itself_and_smoothing_is_zero_phase() -> None:
    assert np.array_equal(_replay("blend", smooth_s=0.0).q, Q_REC)
    smoothed = _replay("blend").q
    assert np.abs(smoothed - Q_REC).max() < 1e-3  # the ends included


def test_smoothing_keeps_a_linear_ramp_linear_ends_included() -> None:
    # zero phase (odd and even windows, one longer than the recording's half): a ramp is not delayed; and
    # the ends, padded by odd reflection, keep their slope (held ends would bend them toward flat)
    t = np.arange(600) * TS
    line = np.stack([0.3 + t, -1.0 - 2 * t], axis=1)  # off zero at the start: reflected about the end value
    ramp = Recording(2, TS)
    for row in line:
        ramp.add(row, np.zeros(2), np.zeros(2))
    for smooth_s in (0.02, 0.021, 0.005, 0.3):
        rep = Replay(ramp, line[0], np.array([1.0, -2.0]), start="blend", approach_s=1.0, blend_s=0.1,
                     smooth_s=smooth_s)
        np.testing.assert_allclose(rep.q, line, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rep.dq, np.broadcast_to([1.0, -2.0], line.shape), rtol=0, atol=1e-9)
        # so the stop starts at the ramp's own speed: at rest half of STOP_S of that speed past its end
        _, q, dq, _, _ = _run(rep, len(line) + STOP + 10)
        np.testing.assert_allclose(q[-1], line[-1] + np.array([1.0, -2.0]) * STOP_S / 2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dq[-1], 0.0, rtol=0, atol=1e-12)


def test_a_single_sample_replays_as_a_hold() -> None:
    rec = Recording(2, TS)
    rec.add(np.array([0.5, -0.5]), np.zeros(2), np.zeros(2))
    rep = Replay(rec, np.array([0.5, -0.5]), np.zeros(2), start="blend", approach_s=1.0, blend_s=0.1, smooth_s=0.02)
    assert rep.state == "replay"
    states, q, dq, ddq, tau = _run(rep, 1 + STOP + 200)
    assert np.array_equal(q, np.broadcast_to([0.5, -0.5], q.shape))  # at rest from the start: it holds
    assert not dq.any() and not ddq.any() and not tau.any()
    # its sample, then the stop (from rest: no motion) before "done"
    assert [(s, len(list(g))) for s, g in itertools.groupby(states)] == [("replay", 1 + STOP), ("done", 200)]
    assert rep.state == "done"


def test_bad_replays_raise() -> None:
    with pytest.raises(LocalError, match="needs a recording with samples"):
        Replay(Recording(2, TS), np.zeros(2), np.zeros(2), start="blend", approach_s=1.0, blend_s=0.1, smooth_s=0.0)
    with pytest.raises(LocalError, match="none of approach, blend, nearest"):
        _replay("jump")


_offset = st.floats(min_value=-0.5, max_value=0.5)


@settings(max_examples=20, deadline=None)
@given(st.sampled_from(STARTS), st.lists(_offset, min_size=4, max_size=4), st.integers(0, 599))
def test_any_start_meets_the_slave_and_moves_smoothly(start: str, offsets: list[float], at: int) -> None:
    rec = _recording(600)
    q0 = rec.arrays()[0][at] + np.array(offsets[:2])
    dq0 = np.array(offsets[2:]) * 2  # up to 1 rad/s
    rep = Replay(rec, q0, dq0, start=start, approach_s=APPROACH_S, blend_s=BLEND_S, smooth_s=SMOOTH_S)
    # a blend that outlasts the recording goes on past its end (test_a_blend_longer_than_the_rest_... below)
    _, q, dq, _, _ = _run(rep, int(round(APPROACH_S / TS)) + 600 + STOP + 100)  # into "done"
    assert rep.state == "done"
    np.testing.assert_allclose(q[0], q0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dq[0], dq0, rtol=0, atol=1e-12)
    # a 0.5 rad offset blended out in 0.3 s moves at most ~1.875 * 0.5 / 0.3 + the motion's 1 rad/s + dq0
    assert np.abs(np.diff(q, axis=0)).max() < 0.01
    # and ends held at rest where the recording's stop ends, the offset at the switch blended out
    np.testing.assert_allclose(q[-1], rep.q[-1] + rep.dq[-1] * (STOP_S / 2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dq[-1], 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("blend_s", [BLEND_S, 1.0])  # ends within the stop; outlasts the recording and its stop
@pytest.mark.parametrize("start", ["blend", "nearest"])
def test_a_blend_longer_than_the_rest_of_the_recording_goes_on_past_its_end(start: str, blend_s: float) -> None:
    # blend: a recording shorter than blend_s; nearest: the slave nearest a sample close to the end
    rec = _recording(200) if start == "blend" else REC
    q0 = rec.arrays()[0][0 if start == "blend" else ROWS - 50] + np.array([0.12, -0.09])
    dq0 = np.array([0.3, -0.2])
    rep = Replay(rec, q0, dq0, start=start, approach_s=APPROACH_S, blend_s=blend_s, smooth_s=SMOOTH_S)
    rest = rec.rows - rep.j0  # periods of the recording from j0
    assert rest * TS < BLEND_S
    active = max(rest + STOP, int(round(blend_s / TS)))  # "done" neither before the stop ends nor the blend
    states, q, dq, _, _ = _run(rep, active + 200)
    assert [(s, len(list(g))) for s, g in itertools.groupby(states)] == [("replay", active), ("done", 200)]
    # at the recording's last sample the offset is still there: the blend goes on through the stop
    assert np.abs(q[rest - 1] - rep.q[-1]).max() > 1e-3
    assert np.abs(np.diff(q, axis=0)).max() < 0.01  # no jump at the recording's end
    central = (q[2:active] - q[:active - 2]) / (2 * TS)
    np.testing.assert_allclose(central, dq[1:active - 1], rtol=0, atol=0.02)
    # held at rest where the stop ends, the offset blended out
    assert np.array_equal(q[active:], np.broadcast_to(q[active], q[active:].shape))
    np.testing.assert_allclose(q[-1], rep.q[-1] + rep.dq[-1] * (STOP_S / 2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dq[active:], 0.0, rtol=0, atol=1e-12)


def test_a_streamed_recording_part_is_a_replay_file_too(tmp_path) -> None:
    from common.control.replay import RECORDING_FIELDS
    from common.runtime.recorder import LogOptions, Recorder

    q, dq, tau = _motion(250)
    part = Recorder(2, folder=tmp_path / "recording.part", options=LogOptions(chunk_rows=64), fields=RECORDING_FIELDS)
    for k, row in enumerate(zip(q, dq, tau)):  # as the robot node streams it, with a jittery wall clock
        part.row(k * TS + 1e-6 * (k % 3), 100.0 + k * TS, q=row[0], dq=row[1], tau_int=row[2])
        part.due()
    part.flush()  # as a kill -9 after an append leaves it: no close
    back = Recording.load(tmp_path / "recording.part", 2, TS)
    for got, want in zip(back.arrays(), (q, dq, tau), strict=True):
        assert np.array_equal(got, want)
    with pytest.raises(ConfigError, match="a robot with 2 joints; this robot has 7"):
        Recording.load(tmp_path / "recording.part", 7, TS)
