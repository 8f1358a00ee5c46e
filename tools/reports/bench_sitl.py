"""The SITL figures of ``auvftc bench``: realtime runs of ``auvftc sitl`` (loop lateness, missed
deadlines, pose -> setpoint latency, peak RSS), the lockstep run's process, and the live view's
cost per tick (``bench_live``)."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from auvftc import config as config_mod
from auvftc.schema import Config
from auvftc.tools.metrics import percentiles


class RssMonitor:
    """Polls /proc for descendants of this process; peak VmHWM per subcommand name."""

    def __init__(self, period_s: float = 0.2):
        self.period = period_s
        self.peak_kb: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> RssMonitor:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        me = os.getpid()
        while not self._stop.is_set():
            self.sample(me)
            self._stop.wait(self.period)

    def sample(self, root: int) -> None:
        parents: dict[int, int] = {}
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                try:
                    stat = Path(f"/proc/{entry}/stat").read_text()
                    parents[int(entry)] = int(stat[stat.rindex(")") + 2:].split()[1])
                except (OSError, ValueError):
                    continue
        for pid in parents:
            p, depth = parents.get(pid), 0
            while p is not None and p != root and p > 1 and depth < 10:
                p, depth = parents.get(p), depth + 1
            if p != root:
                continue
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                status = Path(f"/proc/{pid}/status").read_text()
            except OSError:
                continue
            name = next((a.decode() for a in argv if a.decode() in ("run", "sim", "sitl")), None)
            hwm = next((int(line.split()[1]) for line in status.splitlines() if line.startswith("VmHWM:")), 0)
            if name is not None:
                self.peak_kb[name] = max(self.peak_kb.get(name, 0), hwm)


def sitl_config(cfg: Config, rate_hz: float, directory: str) -> str:
    """``cfg`` at ``rate_hz``, the pose streams it uses requested at that rate (a faster loop asks
    for fresher poses), written where ``auvftc sitl`` can read it."""
    pose = "LOCAL_POSITION_NED" if cfg.link.position_source == "local" else "GLOBAL_POSITION_INT"
    rates = {f"link.stream_rates.{name}": max(getattr(cfg.link.stream_rates, name), rate_hz)
             for name in (pose, "ATTITUDE")}
    return str(config_mod.write_resolved(config_mod.replace(cfg, **{"controller.rate_hz": rate_hz, **rates}),
                                         Path(directory) / f"bench_{int(rate_hz)}hz.yaml"))


def run_sitl(config_path: str, duration: float, lockstep: bool, log_dir: str) -> tuple[dict[str, Any], float]:
    cmd = [sys.executable, "-m", "auvftc", "sitl", "--config", config_path, "--duration", f"{duration:g}",
           "--json", "--log-dir", log_dir]
    if lockstep:
        cmd.append("--lockstep")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration * 4 + 120)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"auvftc sitl exited {proc.returncode}: {tail}")
    return json.loads(proc.stdout.strip().splitlines()[-1]), wall


def pose_to_setpoint_latency_ns(log: str, position_source: str) -> list[int]:
    """For each MANUAL_CONTROL sent: its send time minus the arrival of the latest pose frame."""
    from mcap.reader import make_reader
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    pose_id = (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED if position_source == "local"
               else mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    events: list[tuple[int, int]] = []  # (t_ns, 0 = pose in, 1 = setpoint out)
    with open(log, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/mavlink/in", "/mavlink/out"]):
            msg_id = json.loads(message.data)["msg_id"]
            if channel.topic == "/mavlink/in" and msg_id == pose_id:
                events.append((message.log_time, 0))
            elif channel.topic == "/mavlink/out" and msg_id == mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL:
                events.append((message.log_time, 1))
    events.sort()
    last_pose, out = None, []
    for t, kind in events:
        if kind == 0:
            last_pose = t
        elif last_pose is not None:
            out.append(t - last_pose)
    return out


def bench_realtime(cfg: Config, rate_hz: float, duration: float, tmp: str) -> dict[str, Any]:
    path = sitl_config(cfg, rate_hz, tmp)
    with RssMonitor() as mon:
        summary, _ = run_sitl(path, duration, False, str(Path(tmp) / f"logs_{int(rate_hz)}"))
    loop = summary.get("loop") or {}
    lat = pose_to_setpoint_latency_ns(summary["log"], cfg.link.position_source)
    return {
        "rate_hz": rate_hz, "duration_s": duration,
        "loop_lateness_ms": {k: loop["lateness_ms"][k] for k in ("p50", "p99", "max")} if loop else None,
        "compute_us": loop.get("compute_us"),
        "missed_deadlines": loop.get("missed_deadlines"),
        "latency_ms": percentiles(np.asarray(lat, dtype=float) / 1e6) if lat else None,
        "schedule": (summary.get("service") or {}).get("schedule"),
        "gc": (summary.get("service") or {}).get("gc"),  # the service's collections (a missed deadline's suspect)
        "ticks": summary.get("ticks"),
        "peak_rss_mb": {k: v / 1024 for k, v in mon.peak_kb.items()},
    }


LIVE_LAYOUT = ("/pose_foxglove", "/tf", "/tracking_error", "/tau", "/reference", "/loop", "/failsafe", "/log")


def bench_live(config_path: str, duration: float, log_dir: str,
               subscribe: tuple[str, ...] | None = LIVE_LAYOUT) -> dict[str, Any]:
    """``live_us_per_tick``: what ``auvftc run --live`` adds per tick, measured in a realtime SITL run
    (``auvftc sim`` + ``auvftc run --live 127.0.0.1:0``, the config's rate) with a WebSocket client
    subscribed for the whole run to the channels of a typical layout (``subscribe``; None = every
    channel, raw MAVLink frames included: the worst case): the recorder reader thread's CPU time in the live tap
    and the live view's sender thread and front (``service/io/subprotocol.py``: its copying to the
    client) per tick (``stats.live.cpu_ns_total`` / ticks; the front's part ``front_us_per_tick``; the wall
    time of the SDK calls as ``live_wall_us_per_tick``; the control loop's thread adds nothing), the run's missed
    deadlines and lateness, and what the client received."""
    import asyncio
    import struct

    from auvftc import procs
    from auvftc.tools import metrics
    from auvftc.tools.logs import logread, runseries

    try:
        import foxglove  # noqa: F401  (the live extra)
        import websockets
    except ImportError as exc:
        return {"live_us_per_tick": None, "reason": f"needs the live and dev extras ({exc.name} missing)"}
    sim = procs.Plant(config_path, mode="realtime", port=0, timeout=30.0)
    run = None
    try:
        run = procs.ServiceProc(config_path, sim.port, log_dir, "--duration", f"{duration:g}",
                                "--live", "127.0.0.1:0")
        if run.err is None or run.err.wait_for("live view on ", 30.0) is None:
            raise RuntimeError("auvftc run --live did not announce its address")
        line = next(ln for ln in run.err.text().splitlines() if "live view on " in ln)
        url = line.split("live view on ", 1)[1].split()[0]
        received: dict[str, int] = {}

        async def client() -> None:
            async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                          compression=None) as ws:
                topics: dict[int, str] = {}
                with contextlib.suppress(websockets.ConnectionClosed):
                    async for frame in ws:
                        if isinstance(frame, str):
                            msg = json.loads(frame)
                            if msg.get("op") == "advertise":
                                subs = [{"id": ch["id"], "channelId": ch["id"]} for ch in msg["channels"]
                                        if subscribe is None or ch["topic"] in subscribe]
                                topics.update({ch["id"]: ch["topic"] for ch in msg["channels"]})
                                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        elif frame[0] == 1:
                            topic = topics.get(struct.unpack_from("<I", frame, 1)[0], "?")
                            received[topic] = received.get(topic, 0) + 1

        reader = threading.Thread(target=lambda: asyncio.run(client()), daemon=True)
        reader.start()
        rc, result = run.wait(duration * 2 + 60)
        reader.join(10.0)
        if rc != 0 or result is None:
            raise RuntimeError(f"auvftc run --live exited {rc}")
        stats = result
    finally:
        if run is not None:
            run.stop()
        sim.stop()
    loop = metrics.summarize(logread.scan(stats["log"], runseries.RUN_TOPICS))["loop"] or {}
    live = stats.get("live") or {}
    ticks = stats.get("ticks") or 0
    return {"duration_s": duration, "ticks": ticks, "subscribed": "all" if subscribe is None else list(subscribe),
            "live_us_per_tick": live.get("cpu_ns_total", 0) / ticks / 1e3 if ticks else None,
            "live_wall_us_per_tick": live.get("publish_ns_total", 0) / ticks / 1e3 if ticks else None,
            "front_us_per_tick": live.get("front_cpu_ns_total", 0) / ticks / 1e3 if ticks else None,
            "cpu_us_per_message": live.get("cpu_us_per_message"), "published": live.get("published"),
            "received": sum(received.values()), "received_tracking_error": received.get("/tracking_error", 0),
            "missed_deadlines": stats.get("missed_deadlines"),
            "loop_lateness_ms": loop.get("lateness_ms"), "compute_us": loop.get("compute_us")}
