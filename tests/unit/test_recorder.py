"""MCAP recorder: files written for real and read back with the mcap reader."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from helpers import example_tick, wait_until
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config
from auvftc.config import config_hash
from auvftc.schema import Config, RecorderConfig
from auvftc.service.io import topics
from auvftc.service.io.recorder import Recorder, RecorderError
from auvftc.service.timesync import TimeEstimate
from auvftc.tools.logs import logread, logrepair
from auvftc.tools.reports.bench import bench_recorder

T0 = 5_000_000_000  # the service clock does not start at 0


def _frame(msg) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
    return msg.pack(mav)


def _record_everything(rec: Recorder, ticks: int = 60) -> None:
    hb = _frame(mavlink.MAVLink_heartbeat_message(18, 0, 0, 0, 4, 3))
    for i in range(ticks):
        t_ns = T0 + i * 20_000_000
        rec.write_tick(example_tick(i * 0.02), t_ns, limits=(60.0, 60.0, 15.0))
        rec.write("/loop", t_ns, topics.loop_message(i, t_ns, 0.2, 900.0, missed=0))
        rec.write("/truth", t_ns, topics.truth_message(i * 0.02, [1, 2, 0.3], [0.5, 0, 0.1]))
        rec.write("/setpoint", t_ns, topics.setpoint_message(
            i * 0.02, mavlink.MAVLink_manual_control_message(1, 120, -40, 500, 7, 0), True))
        rec.write_raw("out", t_ns, hb, 0, 255, 191)
    rec.write("/failsafe", T0, topics.failsafe_message("ok", "hold", "pose timeout"))
    rec.write("/location", T0, topics.location_message(T0, 473769000, 85417000, -1500))
    rec.write("/origin", T0, topics.origin_message(47.3769, 8.5417, (0.0, 0.0), "start"))
    rec.write("/relocation", T0, topics.relocation_message((8.0, 0.5, 0.0), (8.0, 0.5, 0.0), True))
    rec.write("/vehicle_time", T0, topics.vehicle_time_message(
        TimeEstimate(T0, -1.5e9, 12.0, 2.5e6, "timesync", 8), 5_000_000))
    rec.write("/log", T0, topics.log_message(T0, "started", "info"))
    rec.write("/reference_path", T0, topics.reference_path_message(T0, [(0.0, 0.0), (0.5, 0.1)]))
    rec.write("/current", T0, topics.current_message(0.0, -0.14, -0.14, 0.01))
    rec.write_raw("in", T0, hb, 0, 1, 1, name="HEARTBEAT")


def _read(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        msgs = [(s, c, m) for s, c, m in reader.iter_messages()]
    return summary, meta, msgs


def test_channels_have_schemas_and_messages_validate(tmp_path: Path) -> None:
    cfg = Config()
    with Recorder(cfg.recorder, cfg, path=tmp_path / "run.mcap", synchronous=True) as rec:
        _record_everything(rec)
    summary, meta, msgs = _read(tmp_path / "run.mcap")
    assert set(c.topic for c in summary.channels.values()) == set(topics.TOPICS)
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "json" and schema.encoding == "jsonschema"
        assert schema.name == topics.TOPICS[ch.topic].schema_name
        jsonschema.Draft202012Validator.check_schema(json.loads(schema.data))
    validators: dict[int, jsonschema.Draft202012Validator] = {}
    seen = set()
    for schema, channel, message in msgs:
        v = validators.setdefault(schema.id, jsonschema.Draft202012Validator(
            json.loads(schema.data)))
        v.validate(json.loads(message.data))
        seen.add(channel.topic)
    assert seen == set(topics.TOPICS)
    assert meta["config"]["config_hash"] == config_hash(cfg)
    assert json.loads(meta["config"]["config"])["controller"]["kind"] == cfg.controller.kind
    names = {json.loads(m.data)["name"] for _, c, m in msgs if c.topic.startswith("/mavlink")}
    assert names == {"HEARTBEAT"}


def test_log_time_is_unix_time_and_tf_is_static(tmp_path: Path) -> None:
    """Sim time (no offset given): log time = the run's start epoch + t_ns, said in metadata."""
    before = time.time_ns()
    with Recorder(RecorderConfig(), path=tmp_path / "a.mcap", synchronous=True) as rec:
        _record_everything(rec, ticks=3)
    after = time.time_ns()
    _, meta, msgs = _read(tmp_path / "a.mcap")
    run = meta["run"]
    offset = int(run["control_offset_ns"])
    assert before <= offset <= after and offset == rec.offset_ns
    assert (run["log_time"], run["control_clock"], run["unix_offset_ns"]) == ("unix_ns", "sim", "0")
    times = {m.log_time for _, c, m in msgs if c.topic == "/tracking_error"}
    assert times == {offset + T0, offset + T0 + 20_000_000, offset + T0 + 40_000_000}
    # the control clock stays in the message
    assert sorted(json.loads(m.data)["t"] for _, c, m in msgs if c.topic == "/tracking_error") == [0.0, 0.02, 0.04]
    (tf,) = [json.loads(m.data) for _, c, m in msgs if c.topic == "/tf"]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("map", "ned")
    # Foxglove header timestamps = log time
    for _, c, m in msgs:
        if c.topic in ("/pose_foxglove", "/tf", "/log", "/location", "/reference_path"):
            st = json.loads(m.data)["timestamp"]
            assert st["sec"] * 10**9 + st["nsec"] == m.log_time, c.topic
    pose = [json.loads(m.data) for _, c, m in msgs if c.topic == "/pose_foxglove"][0]
    assert pose["frame_id"] == "ned"


def test_monotonic_clock_with_offset_and_taps(tmp_path: Path) -> None:
    """A monotonic service clock: log time = t_ns + the given offset; a tap sees the file's bytes;
    a failing tap is dropped and counted, the file is unaffected."""
    offset = time.time_ns() - time.monotonic_ns()
    seen: list[tuple[str, int, bytes]] = []

    def bad(topic: str, t: int, data: bytes) -> None:
        raise RuntimeError("client gone")

    with Recorder(RecorderConfig(), path=tmp_path / "m.mcap", unix_offset_ns=offset) as rec:
        rec.add_tap(lambda *m: seen.append(m))
        rec.add_tap(bad)
        _record_everything(rec, ticks=5)
    _, meta, msgs = _read(tmp_path / "m.mcap")
    assert meta["run"]["control_clock"] == "monotonic" and int(meta["run"]["control_offset_ns"]) == offset
    logged = sorted((c.topic, m.log_time, m.data) for _, c, m in msgs if c.topic != "/tf")
    assert sorted(seen) == logged
    assert min(t for _, t, _ in seen) == T0 + offset
    assert rec.stats()["tap_errors"] == 1


def test_non_finite_values_are_written_as_null(tmp_path: Path) -> None:
    tick = example_tick(0.0)
    tick.e = np.array([np.nan, 1.0, np.inf])
    with Recorder(RecorderConfig(), path=tmp_path / "n.mcap", synchronous=True) as rec:
        rec.write_tick(tick, T0)
        rec.write("/loop", T0, {"tick": 0, "t_sched_ns": 0, "lateness_ms": math.nan,
                                "compute_us": 1.0, "missed": 0})
    _, _, msgs = _read(tmp_path / "n.mcap")
    by_topic = {c.topic: json.loads(m.data) for _, c, m in msgs}
    assert by_topic["/tracking_error"]["x"] is None and by_topic["/tracking_error"]["psi"] is None
    assert by_topic["/loop"]["lateness_ms"] is None


def test_a_tick_writes_the_tick_topics() -> None:
    """``TICK_TOPICS`` (what the recorder counts a dropped tick as) is what a tick writes."""
    assert [topic for topic, _ in topics.tick_messages(example_tick(0.0))] == list(topics.TICK_TOPICS)


def test_rotation_by_time_and_retention(tmp_path: Path) -> None:
    cfg = RecorderConfig(directory=str(tmp_path / "logs"), rotate_s=1.0, keep_files=3)
    with Recorder(cfg, run_name="rot", synchronous=True) as rec:
        for i in range(250):  # 5 s of log time at 50 Hz
            rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    assert len(rec.files) == 5
    left = sorted((tmp_path / "logs").glob("*.mcap"))
    assert left == sorted(rec.files[-3:])
    for p in left:
        c = logrepair.check(p)
        assert c["ok"], c
        s = logread.scan(p)
        assert s.count("/tf") == 1 and "run" in s.metadata


def test_every_rotated_file_states_the_frame_it_is_in(tmp_path: Path) -> None:
    """/origin (the NED origin the positions are relative to) is written once, at the start and at
    a re-anchor; a file rotated after it begins with the newest one, so its positions can still
    be scored against the plant's truth (the chaos soak's rotated files lost theirs when the
    heartbeat-paced repeat fell between rotations)."""
    cfg = RecorderConfig(directory=str(tmp_path / "logs"), rotate_s=1.0)
    with Recorder(cfg, run_name="rot", synchronous=True) as rec:
        rec.write("/origin", T0, topics.origin_message(47.3769, 8.5417, (0.0, 0.0), "start"))
        for i in range(200):  # 4 s at 50 Hz, the origin moved at 2.5 s
            if i == 125:
                rec.write("/origin", T0 + i * 20_000_000, topics.origin_message(47.3769, 8.5417, (1.0, -2.0),
                                                                                "re-anchor"))
            rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    assert len(rec.files) == 4
    firsts = []
    for p in rec.files:
        s = logread.scan(p)
        (t0, first), *_ = s.payloads("/origin")
        assert t0 == min(t for msgs in s.messages.values() for t, _ in msgs)  # at the file's start
        firsts.append(first["reason"])
    assert firsts == ["start", "start", "start", "re-anchor"]


def test_unwritable_directory_raises_at_construction(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(RecorderError, match="cannot write logs"):
        Recorder(RecorderConfig(directory=str(blocker / "logs")))


def test_writer_failure_is_reported_not_raised(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    errors: list[str] = []
    rec = Recorder(RecorderConfig(directory=str(logs), rotate_s=0.5), on_error=errors.append)
    for i in range(10):
        rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    rec.flush()
    # the recorder process has written and flushed the first file's ticks (its count comes back
    # after a flush) before the directory goes
    wait_until(lambda: rec.messages > 0, 30.0, what="the first ticks recorded")
    shutil.rmtree(logs)
    logs.write_text("the log directory is now a file")  # the next rotation cannot open
    for i in range(10, 100):  # crosses the 0.5 s rotation point: never raises here
        rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    wait_until(lambda: rec.error, 30.0, what="the writer's failure reported")
    assert rec.error and errors == [rec.error]
    rec.write("/log", T0, topics.log_message(T0, "after the failure"))
    stats = rec.close()
    assert stats["error"] == rec.error and stats["dropped"] > 0


def test_full_queue_drops_and_counts(tmp_path: Path) -> None:
    rec = Recorder(RecorderConfig(directory=str(tmp_path), queue_size=100))
    n = 20000
    for i in range(n):
        rec.write("/loop", T0 + i, topics.loop_message(i, T0 + i, 0.0, 1.0))
    stats = rec.close()
    assert stats["dropped"] > 0 and stats["messages"] + stats["dropped"] == n
    assert logread.scan(rec.files[0]).count("/loop") == stats["messages"]


def test_wait_when_full_loses_nothing(tmp_path: Path) -> None:
    """Sim time (lockstep): a full hand-off waits for the recorder process instead of dropping."""
    rec = Recorder(RecorderConfig(directory=str(tmp_path), queue_size=100), wait_when_full=True)
    n = 20000
    for i in range(n):
        rec.write("/loop", T0 + i, topics.loop_message(i, T0 + i, 0.0, 1.0))
    stats = rec.close()
    assert stats["dropped"] == 0 and stats["messages"] == n
    assert logread.scan(rec.files[0]).count("/loop") == n


def test_wait_when_full_bounds_the_backlog_and_keeps_the_writer_at_our_priority(tmp_path: Path) -> None:
    """Lockstep: a stalled writer stops the caller within ~100 ticks (no seconds of backlog to
    drain at stop, which a loaded machine could not finish in time), and runs un-niced."""
    import threading

    rec = Recorder(RecorderConfig(directory=str(tmp_path)), wait_when_full=True)
    assert os.getpriority(os.PRIO_PROCESS, rec.pid) == os.getpriority(os.PRIO_PROCESS, 0)
    done = [0]

    def caller() -> None:
        for i in range(400):
            rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
            done[0] += 1

    os.kill(rec.pid, signal.SIGSTOP)
    try:
        th = threading.Thread(target=caller)
        th.start()
        wait_until(lambda: done[0] > 0, timeout=20.0, what="the first hand-off")
        time.sleep(1.0)  # the caller fills the hand-off, then waits
        held = done[0]
    finally:
        os.kill(rec.pid, signal.SIGCONT)
    th.join(30.0)
    stats = rec.close()
    assert 0 < held <= 140, held
    assert stats["dropped"] == 0 and logread.scan(rec.files[0]).count("/tracking_error") == 400


def test_a_service_recorder_runs_niced(tmp_path: Path) -> None:
    """Realtime: the writer yields the cores to the control loop (it has seconds of pipe)."""
    rec = Recorder(RecorderConfig(directory=str(tmp_path)))
    try:
        assert os.getpriority(os.PRIO_PROCESS, rec.pid) >= os.getpriority(os.PRIO_PROCESS, 0) + 10 or \
            os.getpriority(os.PRIO_PROCESS, rec.pid) == 19
    finally:
        rec.close()


def test_flushed_data_is_readable_before_close(tmp_path: Path) -> None:
    rec = Recorder(RecorderConfig(directory=str(tmp_path), flush_interval_s=0.1))
    for i in range(50):
        rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    # the writer flushes on its own (no close, no explicit flush)
    s = wait_until(lambda: (sc := logread.scan(rec.path)).count("/tracking_error") == 50 and sc,
                   timeout=20.0, what="the writer's periodic flush")
    assert not s.finished
    rec.close()
    assert logread.scan(rec.files[0]).finished


def test_bench_recorder_reports_figures() -> None:
    b = bench_recorder(config.load(config.preset_dir() / "default.yaml"), ticks=100)
    assert b["messages"] == 100 * 11 and b["dropped"] == 0  # 10 a tick and /current (the preset's estimate)
    assert b["caller_us_per_tick"] > 0 and b["mb_per_hour"] > 0


def test_sigkill_of_the_recorder_process_is_reported_and_never_blocks(tmp_path: Path) -> None:
    """The caller keeps writing after the process dies: reported once, everything after counted."""
    errors: list[str] = []
    rec = Recorder(RecorderConfig(directory=str(tmp_path), flush_interval_s=0.1), on_error=errors.append)
    assert rec.pid is not None and rec.pid != os.getpid()
    for i in range(20):
        rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    rec.flush()
    wait_until(lambda: logread.scan(rec.files[0]).count("/tracking_error") == 20, timeout=20.0,
               what="the first ticks on disk")
    os.kill(rec.pid, signal.SIGKILL)
    wait_until(lambda: rec.error, timeout=20.0, what="the death reported")
    assert "recorder process died" in rec.error and "signal 9" in rec.error and errors == [rec.error]
    before = rec.dropped
    for i in range(20, 70):  # never raises, never blocks
        rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    stats = rec.close(timeout=5.0)
    assert stats["dropped"] == before + 50 * 9 and stats["error"] == rec.error
    assert logread.scan(rec.files[0]).count("/tracking_error") == 20  # readable up to the last flush


def test_end_of_input_finishes_the_file(tmp_path: Path) -> None:
    """The process finishes the file (summary, indexes) from what it read, once input ends."""
    rec = Recorder(RecorderConfig(directory=str(tmp_path), flush_interval_s=10.0))
    for i in range(30):
        rec.write_tick(example_tick(i * 0.02), T0 + i * 20_000_000)
    stats = rec.close()
    assert stats["messages"] == 30 * 9 and stats["dropped"] == 0 and stats["writer_cpu_ns"] > 0
    assert logrepair.check(rec.files[0])["ok"] and logread.scan(rec.files[0]).finished


def test_process_mode_writes_the_same_messages_as_synchronous(tmp_path: Path) -> None:
    """The hand-off (plain lists over a pipe) loses nothing: the recorder process writes byte for
    byte the messages the inline writer does, numpy vectors and non-finite numbers included."""
    offset = 1_700_000_000 * 10**9
    files = {}
    for sync in (True, False):
        p = tmp_path / f"{sync}.mcap"
        with Recorder(RecorderConfig(), path=p, synchronous=sync, unix_offset_ns=offset) as rec:
            _record_everything(rec, ticks=20)
            tick = example_tick(0.5)
            tick.e_true = np.array([np.nan, 0.25, -1.0])
            rec.write_tick(tick, T0, limits=np.array([60.0, 60.0, 15.0]))
            rec.write("/loop", T0, {"tick": 3, "t_sched_ns": 0, "lateness_ms": math.inf,
                                    "compute_us": 1.0, "missed": 0})
        files[sync] = sorted((c.topic, m.log_time, m.data) for _, c, m in _read(p)[2])
    assert files[False] == files[True] and len(files[True]) > 20 * 13
