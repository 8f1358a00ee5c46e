"""``auvftc sitl --lockstep --live`` watched with Foxglove's own client: ``@foxglove/ws-protocol``'s
``FoxgloveClient`` under node (tests/foxglove_client/, installed by ``./run setup`` with ``npm ci``),
which offers only the subprotocol ``foxglove.websocket.v1``. It is advertised every recorded
topic, subscribes to /tracking_error and receives its messages as the mission flies, paced to
real time (a lockstep mission otherwise runs many times faster than that).

The byte-for-byte comparison of the live messages with the log is tests/integration/test_live.py.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest

from auvftc import procs
from auvftc.service.io.topics import TOPICS
from auvftc.tools.logs import logread

pytest.importorskip("foxglove")

ROOT = Path(__file__).resolve().parents[2]
CLIENT_DIR = ROOT / "tests" / "foxglove_client"
SITL = ROOT / "config" / "sitl_paper.yaml"
DURATION_S = 8.0
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(NODE is None, reason="node is not installed (the Foxglove client runs under it)")


def test_the_foxglove_client_watches_a_paced_lockstep_mission(tmp_path: Path) -> None:
    assert (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir(), \
        "the Foxglove client is not installed: ./run setup (npm ci in tests/foxglove_client)"
    t0 = time.monotonic()
    sitl = procs.Child(procs.auvftc_cmd("sitl", SITL, "--lockstep", "--duration", f"{DURATION_S:g}",
                                        "--live", "127.0.0.1:0", "--log-dir", str(tmp_path / "logs"), "--json"))
    client = None
    try:
        assert sitl.err is not None
        sitl.err.expect("live view on ", 60)
        line = next(ln for ln in sitl.stderr_text().splitlines() if "live view on " in ln)
        url = line.split("live view on ", 1)[1].split()[0]
        # COUNT 0: every message until the service closes the connection at the end of the mission
        client = procs.Child([NODE, "client.mjs", url, "/tracking_error", "0", "120"], cwd=CLIENT_DIR)
        rc, summary = sitl.wait(DURATION_S * 4 + 90)
        took_s = time.monotonic() - t0
        client_rc, _ = client.wait(30)
    finally:
        sitl.kill()
        if client is not None:
            client.kill()
    assert rc == 0 and summary is not None, sitl.stderr_text()[-3000:]
    events = [json.loads(ln) for ln in client.out.text().splitlines()]
    assert client_rc == 0, (client.stderr_text(), events[-3:])
    assert events[0] == {"event": "open", "protocol": "foxglove.websocket.v1"}
    assert not [e for e in events if e["event"] == "error"], events
    assert events[1]["event"] == "serverInfo" and events[1]["name"] == "auvftc"
    channels = {c["topic"]: c for e in events if e["event"] == "advertise" for c in e["channels"]}
    assert set(channels) == set(TOPICS)
    for name, ch in channels.items():
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == ("json", "jsonschema",
                                                                             TOPICS[name].schema_name)
    msgs = [e for e in events if e["event"] == "message"]
    assert len(msgs) >= 0.5 * DURATION_S * 50, len(msgs)  # 50 Hz ticks, most of the mission
    assert all({"t", "x", "y", "psi"} <= set(m["payload"]) for m in msgs)
    log_times = [int(m["log_time_ns"]) for m in msgs]
    assert log_times == sorted(log_times) and len(set(log_times)) == len(log_times)
    # paced: the mission's seconds arrive over as many seconds of wall time (loosely: a shared machine)
    sim_span = msgs[-1]["payload"]["t"] - msgs[0]["payload"]["t"]
    wall_span = msgs[-1]["wall_s"] - msgs[0]["wall_s"]
    assert sim_span >= 0.5 * DURATION_S and wall_span >= 0.8 * sim_span, (sim_span, wall_span)
    assert summary["service"]["tracking_wall_s"] >= 0.8 * DURATION_S and took_s >= 0.8 * DURATION_S
    live = summary["service"]["live"]
    assert live["legacy_clients"] == 1 and live["published"] >= len(msgs) and live["errors"] == 0
    # the log has what the layout's 3D panel shows: the pose and the mission path around it
    scan = logread.scan(summary["log"], topics={"/pose_foxglove", "/reference_path"})
    assert scan.count("/pose_foxglove") >= DURATION_S * 50 - 5
    assert scan.count("/reference_path") >= DURATION_S - 1
    path = [p["position"] for p in scan.payloads("/reference_path")[-1][1]["poses"]]
    assert len(path) >= 61 and all(p["z"] == 0.0 for p in path)
