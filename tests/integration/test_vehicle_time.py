"""Vehicle time over the link: TIMESYNC round trips to the plant give each fix its age.

A realtime `auvftc sitl` with 100 ms of link delay each way (``sim.impair_in/out``): the service's
TIMESYNC requests are answered by the plant with its boot clock, the offset is estimated from
the round trips, and the fixes (stamped when the plant sent them) are ~100 ms old on arrival.
With TIMESYNC off the estimate falls back to the message stamps alone.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader

from auvftc import config

ROOT = Path(__file__).resolve().parents[2]


def mission(tmp_path: Path, **changes: object) -> dict:
    cfg = config.replace(config.load(ROOT / "config" / "sitl_paper.yaml"), **changes)
    path = config.write_resolved(cfg, tmp_path / "config.yaml")
    proc = subprocess.run([sys.executable, "-m", "auvftc", "sitl", "--config", str(path), "--duration", "5",
                           "--json", "--log-dir", str(tmp_path / "logs")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_fix_ages_show_the_link_delay(tmp_path):
    m = mission(tmp_path, **{"sim.impair_in.delay_s": 0.1, "sim.impair_out.delay_s": 0.1})
    vt = m["service"]["vehicle_time"]
    assert vt["source"] == "timesync" and vt["timesync_replies"] >= 3 and vt["steps"] == 0
    assert vt["uncertainty_ms"] >= 99  # half a round trip of >= 200 ms
    assert 80 <= vt["pose_age_ms"]["p50"] <= 200 and vt["pose_age_ms"]["n"] > 20
    with open(m["log"], "rb") as f:
        rows = [json.loads(msg.data) for _, _, msg in make_reader(f).iter_messages(topics=["/vehicle_time"])]
    assert rows and all(r["rtt_ms"] >= 199 for r in rows)


def test_without_timesync_the_stamps_give_the_estimate(tmp_path):
    m = mission(tmp_path, **{"link.timesync_rate_hz": 0.0})
    vt = m["service"]["vehicle_time"]
    assert vt["source"] == "passive" and vt["timesync_replies"] == 0
    assert 0 <= vt["pose_age_ms"]["p50"] < 50
