"""Log time is Unix time; logs of earlier versions (log time = control clock) still read.

Real files: a run written by the recorder, and the same run rewritten the way earlier versions
stored it (log time = control clock, ``unix_offset_ns`` in the ``run`` metadata). The log tools
must give the same metrics, the same .tlog and the same start date for both.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import example_tick
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.schema import Config
from auvftc.service.io import topics
from auvftc.service.io.recorder import Recorder

T0 = 3_000_000_000  # control clock at the first tick [ns]


def log(*args: object) -> subprocess.CompletedProcess:
    p = subprocess.run([sys.executable, "-m", "auvftc", "log", *map(str, args)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    return p


def _write_new(path: Path, offset: int, ticks: int = 600) -> None:
    cfg = Config()
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
    with Recorder(cfg.recorder, cfg, path=path, synchronous=True, unix_offset_ns=offset) as rec:
        for i in range(ticks):
            t_ns = T0 + i * 20_000_000
            tick = example_tick(i * 0.02)
            rec.write_tick(tick, t_ns, limits=(60.0, 60.0, 15.0))
            rec.write("/loop", t_ns, topics.loop_message(i, t_ns, 0.1, 800.0))
            rec.write("/truth", t_ns, topics.truth_message(i * 0.02, tick.eta, tick.nu_hat + 0.02))
            if i % 25 == 0:
                msg = mavlink.MAVLink_manual_control_message(1, i, 0, 500, 0, 0)
                rec.write_raw("out", t_ns, msg.pack(mav), msg.id, 255, 191)
        rec.write("/failsafe", T0 + 10**9, topics.failsafe_message("tracking", "hold", "pose timeout"))


def _downgrade(src: Path, dst: Path) -> int:
    """Rewrite ``src`` as an earlier version stored it; returns the Unix offset it records."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        msgs = list(reader.iter_messages())
    offset = int(meta["run"]["control_offset_ns"])
    for key in ("log_time", "control_clock", "control_offset_ns", "log_time_is"):
        meta["run"].pop(key)
    meta["run"]["unix_offset_ns"] = str(offset)
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="auvftc 0.0 (earlier version)")
        for name, data in meta.items():
            w.add_metadata(name, data)
        sid = {s.id: w.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
        cid = {c.id: w.register_channel(c.topic, c.message_encoding, sid[c.schema_id])
               for c in summary.channels.values()}
        for _, ch, m in msgs:
            w.add_message(cid[ch.id], m.log_time - offset, m.data, m.publish_time - offset)
        w.finish()
    return offset


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("clock")
    offset = time.time_ns() - 10 * 86400 * 10**9 - T0  # a run ten days ago
    _write_new(d / "new.mcap", offset)
    assert _downgrade(d / "new.mcap", d / "old.mcap") == offset
    return {"new": d / "new.mcap", "old": d / "old.mcap", "offset": offset, "dir": d}


def test_new_log_time_is_unix_and_metadata_says_so(pair: dict) -> None:
    d = json.loads(log("info", pair["new"], "--json").stdout)
    assert d["start_ns"] == T0 + pair["offset"]
    assert d["clock"] == {"log_time": "unix_ns", "control_clock": "monotonic",
                          "control_offset_ns": pair["offset"], "unix_offset_ns": 0}
    assert d["metadata"]["run"]["log_time"] == "unix_ns"
    day = time.strftime("%Y-%m-%d", time.gmtime((T0 + pair["offset"]) / 1e9))
    assert d["start_utc"].startswith(day)
    assert f"started {day}" in log("info", pair["new"]).stdout


def test_old_logs_read_the_same(pair: dict, tmp_path: Path) -> None:
    new, old = (json.loads(log("info", pair[k], "--json").stdout) for k in ("new", "old"))
    assert old["start_ns"] == T0 and old["clock"]["log_time"] == "control_clock"
    assert old["clock"]["unix_offset_ns"] == pair["offset"]
    assert old["start_utc"] == new["start_utc"]
    # metrics are computed on the control clock: identical
    s_new, s_old = (json.loads(log("summary", pair[k], "--json").stdout) for k in ("new", "old"))
    assert s_new == s_old and s_new["ticks"] == 600 and s_new["failsafe_events"]["count"] == 1
    assert s_new["failsafe_events"]["events"][0]["t_s"] == pytest.approx(1.0)
    # the .tlog carries Unix time either way: byte-identical
    for k in ("new", "old"):
        d = json.loads(log("tlog", pair[k], "--out", tmp_path / f"{k}.tlog", "--json").stdout)
        assert d["frames"] == 24 and d["unix_time"]
    assert (tmp_path / "new.tlog").read_bytes() == (tmp_path / "old.tlog").read_bytes()
    first_us = int.from_bytes((tmp_path / "new.tlog").read_bytes()[:8], "big")
    assert first_us == (T0 + pair["offset"]) // 1000
