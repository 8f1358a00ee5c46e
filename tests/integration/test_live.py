"""``auvftc run --live``: a real WebSocket client on a running lockstep SITL service.

The client speaks the Foxglove WebSocket protocol by hand (the ``websockets`` package): it
reads the channel advertisements, subscribes, and decodes binary message-data frames
(opcode 1, subscription id uint32, timestamp uint64, JSON payload), then checks them against
the MCAP file the same run wrote.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from pathlib import Path

import jsonschema
import pytest

from auvftc import procs
from auvftc.service.io.topics import TOPICS
from auvftc.tools.logs import logread

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

ROOT = Path(__file__).resolve().parents[2]
SITL = ROOT / "config" / "sitl_paper.yaml"
# the Foxglove SDK's name for the protocol, then the original name of the same protocol
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
WANT = ("/pose_foxglove", "/tracking_error")


class RunProcess(procs.ServiceProc):
    """``auvftc run --lockstep --live 127.0.0.1:0`` against a sim port (``procs.ServiceProc``)."""

    def __init__(self, sim_port: int, log_dir: Path, *extra: str):
        super().__init__(SITL, sim_port, log_dir, "--lockstep", "--duration", "600", *extra)

    def wait_url(self, timeout: float = 30.0) -> str:
        assert self.err is not None and self.err.wait_for("live view on ", timeout) is not None, self.stderr_text()
        line = next(ln for ln in self.stderr_text().splitlines() if "live view on " in ln)
        return line.split("live view on ", 1)[1].split()[0]

    def finish(self) -> dict:
        """SIGTERM; the clean exit's ``--json`` stats."""
        rc, stats = self.stop(30)
        assert rc == 0 and stats is not None, self.stderr_text()
        return stats


async def _client(url: str, per_topic: int, timeout: float) -> tuple[str, dict, list]:
    """Connect, subscribe to WANT, collect ``per_topic`` decoded messages of each."""
    got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in WANT}
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, compression=None,
                                  open_timeout=timeout) as ws:
        channels: dict[int, dict] = {}
        subs: dict[int, str] = {}
        infos = []
        deadline = time.monotonic() + timeout
        while any(len(v) < per_topic for v in got.values()):
            frame = await asyncio.wait_for(ws.recv(), max(0.1, deadline - time.monotonic()))
            if isinstance(frame, str):
                msg = json.loads(frame)
                infos.append(msg)
                if msg["op"] == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                        if ch["topic"] in WANT and ch["topic"] not in subs.values():
                            sid = len(subs) + 1
                            subs[sid] = ch["topic"]
                            new.append({"id": sid, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            opcode, sid, ts = struct.unpack_from("<BIQ", frame)
            assert opcode == 1, f"unexpected binary opcode {opcode}"
            got[subs[sid]].append((ts, bytes(frame[13:])))
        return ws.subprotocol, {c["topic"]: c for c in channels.values()}, [infos, got]


def test_live_view_serves_the_recorded_topics(tmp_path: Path, start_sim) -> None:
    sim = start_sim(SITL.read_text(), "--mode", "lockstep", "--port", "0")
    run = None
    try:
        run = RunProcess(sim.port, tmp_path / "logs", "--live", "127.0.0.1:0")
        url = run.wait_url()
        assert url.startswith("ws://127.0.0.1:")
        t_before = time.time_ns()
        protocol, channels, (infos, got) = asyncio.run(_client(url, per_topic=20, timeout=60.0))
        stats = run.finish()
    finally:
        if run is not None:
            run.kill()
    assert protocol in SUBPROTOCOLS
    assert infos[0]["op"] == "serverInfo"
    # every recorder topic is advertised with the MCAP file's schema name and JSON schema
    assert set(channels) == set(TOPICS)
    for name, ch in channels.items():
        assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema"
        assert ch["schemaName"] == TOPICS[name].schema_name
        assert json.loads(ch["schema"]) == TOPICS[name].schema
    # messages decode, validate against their schema, and carry Unix log times
    for topic, msgs in got.items():
        validator = jsonschema.Draft202012Validator(TOPICS[topic].schema)
        for ts, data in msgs:
            validator.validate(json.loads(data))
            assert abs(ts - t_before) < 3600 * 10**9, "log time is not Unix time"
    for ts, data in got["/pose_foxglove"]:
        stamp = json.loads(data)["timestamp"]
        assert stamp["sec"] * 10**9 + stamp["nsec"] == ts
    ts = [t for t, _ in got["/tracking_error"]]
    assert ts == sorted(ts) and len(set(ts)) == len(ts)
    # the live messages are the logged ones: same log time, same bytes
    assert stats["live"]["published"] > 0 and stats["live"]["errors"] == 0
    assert stats["recorder"]["tap_errors"] == 0
    scan = logread.scan(stats["log"], topics=set(WANT))
    for topic in WANT:
        logged = dict(scan.messages[topic])
        for t, data in got[topic]:
            assert logged.get(t) == data
