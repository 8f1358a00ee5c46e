"""`auvftc bench [--quick] [--json]`: performance figures of the hot path, measured in one run.

What is measured (docs/performance.md explains each figure and the targets):

- ``control_step_us``: one controller + observer step (``compute`` + ``advance``, with the
  config's ``controller.substeps``) of the paper controller in closed loop with the plant;
  ``baselines`` the same for ``dsc`` and ``pid``. The RBF size is stated.
- ``control_step_by_rbf``: the paper controller's step with RBF grids of 27, 125, 343 and 729
  centres (3-9 per axis over the config's ranges).
- ``load_start``, ``load_end``: ``os.getloadavg()`` when the bench began and ended.
- ``tick_us``: a full service tick built from the real pieces: a pymavlink-encoded
  GLOBAL_POSITION_INT + ATTITUDE datagram parsed with ``MAVLink.parse_buffer`` -> NED ->
  ``Autopilot.tick`` -> ``manual_control_encode`` + pack -> ``Recorder.write_tick`` (the
  recorder process writing a temporary MCAP, as in the service: the tick pays only the
  non-blocking hand-off), ticks back to back (the process may fall behind and drop then).
  ``tick_us_paced``: the same with a 2 ms idle (not timed) between ticks, as the real loop idles
  for most of its period.
- ``loop_lateness_ms``, ``missed_deadlines``, ``latency_ms``: ``auvftc sitl`` (realtime, 60 s;
  5 s with ``--quick``) at 50 Hz and 200 Hz against the SITL plant, with
  ``config/sitl_paper.yaml`` (the rate overridden, its pose streams requested at that rate);
  latency = pose frame arrival -> next MANUAL_CONTROL
  sent, from the raw frames in the service's MCAP (so it includes the wait for the next tick;
  ``schedule`` is the service's own account: pose-started ticks, pose -> setpoint p50 / p99;
  ``gc`` its garbage collections).
  Top-level keys are the 50 Hz run; ``realtime`` holds both.
- ``simulate_speedup``: simulated seconds per wall second of ``missions.offline.run`` for the
  bench config and for ``paper_table3.yaml`` (1 kHz control).
- ``lockstep_speedup``: ``auvftc sitl --lockstep`` simulated seconds per wall second of the
  control loop (the service's ``tracking_wall_s``); ``lockstep_speedup_with_startup`` over the
  whole command (two process start-ups, start-up handshake and the final log summary included).
- ``recorder_us_per_tick``, ``recorder_writer_us_per_tick``, ``log_bytes_per_sim_hour``:
  ``bench_recorder`` (the recorder alone: the caller's hand-off, the recorder process's CPU).
- ``peak_rss_mb``: VmHWM of the ``auvftc run`` child process (polled from /proc).
- ``live_us_per_tick``: ``bench_live``, a realtime 50 Hz SITL run with ``--live`` and a WebSocket
  client subscribed to every channel: the live tap's CPU time per tick on the recorder's reader
  thread (target <= 50 us) and the run's missed deadlines (target 0).
- ``campaign_runs_per_s``, ``campaign_scaling_2w``, ``campaign_overhead``,
  ``campaign_engine_cpu``: ``bench_campaign``, short offline runs through the campaign's Dask
  path on 1 and 2 local workers, medians of :data:`CAMPAIGN_REPS` repetitions
  (``campaign_repetitions``).

Figures that need the SITL processes are null with a ``reason`` when those fail. ``--report FILE``
writes the figures against the performance targets as a Markdown table (:func:`report_markdown`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from auvftc import config as config_mod
from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service.core.autopilot import KINDS

REPORT_BEGIN, REPORT_END = "<!-- bench:begin -->", "<!-- bench:end -->"
TICK_PAUSE_S = 0.002  # idle between timed ticks in bench_tick (the 50 Hz loop idles ~19.5 ms)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="short runs (< 60 s in all), for CI smoke tests")
    p.add_argument("--skip-sitl", action="store_true", help="skip the SITL process runs (report them as null)")
    p.add_argument("--report", metavar="FILE.md",
                   help="also write the figures against their targets as a Markdown table into FILE.md, "
                        f"between the lines {REPORT_BEGIN!r} and {REPORT_END!r} if it has them (else the whole file)")


# ---------------------------------------------------------------------- helpers
def pct(samples_ns: list[int] | np.ndarray, scale: float = 1e3) -> dict[str, float]:
    """p50 / p99 / max of nanosecond samples, in µs (scale 1e3) or ms (1e6)."""
    a = np.asarray(samples_ns, dtype=float) / scale
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def _closed_loop_states(cfg: Config, n: int) -> list[np.ndarray]:
    """Measured poses of a closed-loop run (so the benchmark sees realistic, moving states)."""
    from auvftc.service.core.autopilot import Autopilot
    from auvftc.sim_bridge.vehicle import SimulatedVehicle

    ap, veh = Autopilot(cfg), SimulatedVehicle(cfg)
    poses = []
    for k in range(n):
        eta = veh.eta.copy()
        poses.append(eta)
        veh.step(ap.dt, ap.tick(k * ap.dt, eta).tau)
    return poses


def bench_control_step(cfg: Config, kind: str, poses: list[np.ndarray]) -> dict[str, Any]:
    """compute + advance of one controller on a replayed pose sequence."""
    from auvftc.service.core.autopilot import Autopilot

    ap = Autopilot(cfg, kind)
    ap.start(0.0, poses[0])
    ctrl, ref = ap.ctrl, ap.reference
    samples = []
    clock = time.perf_counter_ns
    for k, eta in enumerate(poses):
        r = ref.sample(k * ap.dt)
        t0 = clock()
        terms = ctrl.compute(eta, r)
        ctrl.advance(ap.dt, eta, r, terms, terms.tau_cmd)
        samples.append(clock() - t0)
    out = pct(samples)
    out["n"] = len(samples)
    return out


RBF_GRIDS = (3, 5, 7, 9)  # centres per axis: N = 27, 125, 343, 729


def bench_rbf_sizes(cfg: Config, poses: list[np.ndarray]) -> dict[str, Any]:
    """``control_step_by_rbf``: the paper controller's step (as ``control_step_us``) with
    ``observer.rbf`` grids of :data:`RBF_GRIDS` centres per axis (same ranges), keyed by N."""
    out = {}
    for k in RBF_GRIDS:
        rbf = cfg.observer.rbf
        c = config_mod.replace(cfg, **{"observer.rbf.u_grid": (rbf.u_grid[0], rbf.u_grid[1], float(k)),
                                       "observer.rbf.v_grid": (rbf.v_grid[0], rbf.v_grid[1], float(k)),
                                       "observer.rbf.r_grid": (rbf.r_grid[0], rbf.r_grid[1], float(k))})
        out[str(k ** 3)] = bench_control_step(c, "paper", poses)
    return out


def bench_tick(cfg: Config, poses: list[np.ndarray], pause_s: float = 0.0) -> dict[str, Any]:
    """decode -> control -> encode -> record, one service tick from the real pieces.

    ``pause_s`` > 0 idles that long between ticks (outside the timing), as the real loop does
    for most of its period: the recorder process then drains the hand-off between ticks.
    ``pause_s`` = 0: ticks back to back.
    """
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from auvftc.service.core.autopilot import Autopilot
    from auvftc.service.core.frames import geodetic_to_ned, ned_to_geodetic
    from auvftc.service.io.recorder import Recorder
    from auvftc.service.io.topics import loop_message

    lat0, lon0 = 47.0, 8.0
    vehicle = mavlink.MAVLink(None, 1, 1)
    datagrams = []
    for k, eta in enumerate(poses):
        lat, lon = ned_to_geodetic(eta[0], eta[1], lat0, lon0)
        hdg = int(round(math.degrees(eta[2]) % 360 * 100))
        g = vehicle.global_position_int_encode(k * 20, int(round(lat * 1e7)), int(round(lon * 1e7)), 0, 0,
                                               0, 0, 0, hdg)
        a = vehicle.attitude_encode(k * 20, 0.0, 0.0, float(eta[2]), 0.0, 0.0, 0.0)
        datagrams.append(g.pack(vehicle) + a.pack(vehicle))
    service = mavlink.MAVLink(None, 255, 191)
    full_scale = np.array(cfg.actuation.full_scale, dtype=float)
    limits = np.array(cfg.actuation.limits) if cfg.actuation.saturation else None
    ap = Autopilot(cfg)
    samples = []
    clock = time.perf_counter_ns
    with tempfile.TemporaryDirectory() as d:
        rcfg = dataclasses.replace(cfg.recorder, directory=d, keep_files=0, rotate_mb=0)
        rec = Recorder(rcfg, cfg, run_name="bench")
        try:
            for k, data in enumerate(datagrams):
                t_ns = k * round(1e9 / cfg.controller.rate_hz)
                t0 = clock()
                parser = mavlink.MAVLink(None, 255, 191)  # the service parses each datagram afresh
                msgs = parser.parse_buffer(data)
                gpi = next(m for m in msgs if m.get_msgId() == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
                att = next(m for m in msgs if m.get_msgId() == mavlink.MAVLINK_MSG_ID_ATTITUDE)
                x, y = geodetic_to_ned(gpi.lat * 1e-7, gpi.lon * 1e-7, lat0, lon0)
                out = ap.tick(t_ns / 1e9, np.array([x, y, att.yaw]), taken=(t_ns / 1e9, t_ns / 1e9))  # as the loop
                stick = np.clip(np.rint(out.tau / full_scale * 1000), -1000, 1000)
                msg = service.manual_control_encode(1, int(stick[0]), int(stick[1]), 500, int(stick[2]), 0)
                msg.pack(service)
                rec.write_tick(out, t_ns, limits)
                rec.write("/loop", t_ns, loop_message(k, t_ns, 0.0, (clock() - t0) / 1e3))
                samples.append(clock() - t0)
                if pause_s > 0.0:
                    time.sleep(pause_s)
        finally:
            rec.close()
    out = pct(samples)
    out["n"] = len(samples)
    return out


def bench_simulate(cfg: Config, duration_s: float) -> dict[str, Any]:
    from auvftc.missions.offline import run

    c = config_mod.replace(cfg, **{"simulation.duration_s": duration_s})
    t0 = time.perf_counter()
    run(c)
    wall = time.perf_counter() - t0
    return {"sim_s": duration_s, "wall_s": wall, "speedup": duration_s / wall,
            "rate_hz": cfg.controller.rate_hz, "config": cfg.source}


CAMPAIGN_REPS = 3  # repetitions of each worker count (1 with --quick): the medians are reported


def bench_campaign(cfg: Config, quick: bool) -> dict[str, Any]:
    """``campaign_runs_per_s`` with 1 and 2 local Dask workers on the same short runs (the
    config's controller, one noise seed per run) through the campaign's own path
    (``run_campaign``: tasks of several runs, rows to a CSV), and the overhead (scheduling,
    serialisation, the gaps between tasks, the idle tail) as a fraction of the runs' own
    simulate time: (workers x wall - sum of run times) / sum of run times; ``idle_tail`` the part
    of it after each worker's last run (the end of a finite batch, not a cost per run).
    ``campaign_engine_cpu``: the CPU time of this process (client and scheduler), the nannies and
    the workers beyond the runs' own, as a fraction of the runs' CPU time (what the machinery
    costs, whatever else the machine runs). Each worker count is measured :data:`CAMPAIGN_REPS`
    times, 1 and 2 workers alternately on two clusters started once (each worker warmed up:
    imports, not timed); the keys hold the medians (``campaign_scaling_2w`` the median of the
    repetitions' 2-over-1 ratios), ``campaign_repetitions`` every repetition."""
    try:
        from auvftc.tools import campaign as cp
    except ImportError as exc:  # pragma: no cover - the campaign module imports nothing optional at top level
        return {"campaign_runs_per_s": None, "campaign_reason": str(exc)}
    try:
        import distributed  # noqa: F401
    except ImportError:
        return {"campaign_runs_per_s": None, "campaign_reason": "dask is not installed (extra: campaign)"}
    runs, sim_s, reps = (8, 5.0, 1) if quick else (24, 20.0, CAMPAIGN_REPS)
    c = config_mod.replace(cfg, **{"simulation.duration_s": sim_s, "simulation.steady_from_s": 0.0})
    kind = c.controller.kind
    specs = cp.expand(cp.Suite("bench", (cp.Scenario("bench", c),), controllers=(kind,)), [kind], runs, 1)
    engines: dict[int, Any] = {}
    pids: dict[int, list[int]] = {}
    repetitions: list[dict[str, Any]] = []
    try:
        for k in (1, 2):
            eng = engines[k] = cp.Engine(workers=k)
            eng.client.run(cp.execute_run, specs[0].cfg)  # on every worker
            pids[k] = [os.getpid(), *eng.client.run(os.getpid).values(),  # this process, the workers, the nannies
                       *eng.client.run(os.getpid, nanny=True).values()]
        with tempfile.TemporaryDirectory(prefix="auvftc-bench-campaign-") as d:
            for i in range(reps):
                rep: dict[str, Any] = {}
                for k, eng in engines.items():
                    results = cp.Results(Path(d) / f"runs-{i}-{k}.csv", cp.row_columns(specs))
                    done: list[dict[str, Any]] = []
                    cpu0, t0 = _cpu_s(pids[k]), time.perf_counter()
                    try:  # a StringIO is no terminal: no progress bar
                        counts = cp.run_campaign(eng, specs, results, logs_dir=None,
                                                 progress=cp.Progress(runs, stream=io.StringIO()),
                                                 on_result=lambda _spec, res, done=done: done.append(res))
                    finally:
                        results.close()
                    wall, cpu, t_end = time.perf_counter() - t0, _cpu_s(pids[k]) - cpu0, time.time()
                    errors = [r["error"] for r in done if r["error"]]
                    if errors:
                        return {"campaign_runs_per_s": None, "campaign_reason": f"a bench run failed: {errors[0]}"}
                    busy, run_cpu = sum(r["wall_s"] for r in done), sum(r["cpu_s"] for r in done)
                    last: dict[str, float] = {}  # worker -> when its last run ended
                    for r in done:
                        last[r["worker"]] = max(last.get(r["worker"], 0.0), r["t_end"])
                    tail = sum(t_end - t for t in last.values()) + (k - len(last)) * wall
                    rep[str(k)] = {"runs": runs, "sim_s": sim_s, "tasks": counts["tasks"], "wall_s": wall,
                                   "runs_per_s": runs / wall, "run_wall_s": busy / runs,
                                   "overhead": (k * wall - busy) / busy, "idle_tail": tail / busy,
                                   "engine_cpu_ms_per_run": (cpu - run_cpu) / runs * 1e3,
                                   "engine_cpu": (cpu - run_cpu) / run_cpu}
                rep["scaling_2w"] = rep["2"]["runs_per_s"] / rep["1"]["runs_per_s"]
                repetitions.append(rep)
    finally:
        for eng in reversed(engines.values()):  # the last started first: each restores the log level it found
            eng.close()
    per = {k: {f: _median([r[k][f] for r in repetitions]) for f in repetitions[0][k]} for k in ("1", "2")}
    return {"campaign": per, "campaign_runs_per_s": {k: v["runs_per_s"] for k, v in per.items()},
            "campaign_scaling_2w": float(np.median([r["scaling_2w"] for r in repetitions])),
            "campaign_overhead": {k: v["overhead"] for k, v in per.items()},
            "campaign_engine_cpu": {k: v["engine_cpu"] for k, v in per.items()},
            "campaign_repetitions": repetitions}


def _median(values: list[Any]) -> Any:
    """The median; an int for ints that have one (run and task counts)."""
    m = float(np.median(values))
    return int(m) if all(isinstance(v, int) for v in values) and m.is_integer() else m


def _cpu_s(pids: list[int]) -> float:
    """User + system CPU time of these processes (all their threads) from /proc."""
    total = 0
    for pid in pids:
        stat = Path(f"/proc/{pid}/stat").read_text()
        fields = stat[stat.rindex(")") + 2:].split()
        total += int(fields[11]) + int(fields[12])  # utime, stime
    return total / os.sysconf("SC_CLK_TCK")


# ---------------------------------------------------------------------- SITL runs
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


def _sitl_config(cfg: Config, rate_hz: float, directory: str) -> str:
    """``cfg`` at ``rate_hz``, the pose streams it uses requested at that rate (a faster loop asks
    for fresher poses), written where ``auvftc sitl`` can read it."""
    pose = "LOCAL_POSITION_NED" if cfg.link.position_source == "local" else "GLOBAL_POSITION_INT"
    rates = {f"link.stream_rates.{name}": max(getattr(cfg.link.stream_rates, name), rate_hz)
             for name in (pose, "ATTITUDE")}
    return str(config_mod.write_resolved(config_mod.replace(cfg, **{"controller.rate_hz": rate_hz, **rates}),
                                         Path(directory) / f"bench_{int(rate_hz)}hz.yaml"))


def _sitl(config_path: str, duration: float, lockstep: bool, log_dir: str) -> tuple[dict[str, Any], float]:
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
    path = _sitl_config(cfg, rate_hz, tmp)
    with RssMonitor() as mon:
        summary, _ = _sitl(path, duration, False, str(Path(tmp) / f"logs_{int(rate_hz)}"))
    loop = summary.get("loop") or {}
    lat = pose_to_setpoint_latency_ns(summary["log"], cfg.link.position_source)
    return {
        "rate_hz": rate_hz, "duration_s": duration,
        "loop_lateness_ms": {k: loop["lateness_ms"][k] for k in ("p50", "p99", "max")} if loop else None,
        "compute_us": loop.get("compute_us"),
        "missed_deadlines": loop.get("missed_deadlines"),
        "latency_ms": {k: v for k, v in pct(lat, 1e6).items() if k in ("p50", "p99")} if lat else None,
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
    and the live view's sender thread per tick (``stats.live.cpu_ns_total`` / ticks; the wall
    time of the SDK calls as ``live_wall_us_per_tick``; the control loop's thread adds nothing), the run's missed
    deadlines and lateness, and what the client received."""
    import asyncio
    import struct

    from auvftc import procs
    from auvftc.tools import logread, metrics, runseries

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
            "cpu_us_per_message": live.get("cpu_us_per_message"), "published": live.get("published"),
            "received": sum(received.values()), "received_tracking_error": received.get("/tracking_error", 0),
            "missed_deadlines": stats.get("missed_deadlines"),
            "loop_lateness_ms": loop.get("lateness_ms"), "compute_us": loop.get("compute_us")}


def bench_recorder(ticks: int = 3000, rate_hz: float = 50.0) -> dict[str, Any]:
    """The recorder alone, as the service runs it (the recorder process), fed in simulated
    seconds: ``rate_hz`` ticks and their ``/loop`` handed off back to back, a flush, then a
    wait until the process has written them (as the real loop idles between ticks).

    ``caller_us_per_tick``: wall time of the hand-off on the caller's thread (``write_tick`` +
    ``write`` of ``/loop``, what the loop's thread pays); ``writer_us_per_tick``: the recorder
    process's CPU time per tick after its start-up (encoding, compression, writing: none of it
    on the service's GIL); ``writer_wall_us_per_tick``: wall time from the first hand-off to the
    finished file, waits included; file size per simulated hour. No raw MAVLink frames."""
    from auvftc.schema import RecorderConfig
    from auvftc.service.io.recorder import Recorder
    from auvftc.service.io.topics import example_tick, loop_message

    sample = [example_tick(i / rate_hz) for i in range(ticks)]
    dt_ns = round(1e9 / rate_hz)
    per_s = max(1, round(rate_hz))
    with tempfile.TemporaryDirectory() as d:
        cfg = RecorderConfig(directory=d, rotate_mb=0, keep_files=0, flush_interval_s=10.0)
        rec = Recorder(cfg, run_name="bench")
        caller_ns = 0
        t_start = time.perf_counter_ns()
        for i, tick in enumerate(sample):
            t0 = time.perf_counter_ns()
            rec.write_tick(tick, i * dt_ns)
            rec.write("/loop", i * dt_ns, loop_message(i, i * dt_ns, 0.1, 800.0))
            caller_ns += time.perf_counter_ns() - t0
            if (i + 1) % per_s == 0:
                rec.flush()
                deadline = time.monotonic() + 30.0
                while rec.messages + rec.dropped < (i + 1) * 10 and time.monotonic() < deadline:
                    time.sleep(0.001)
        stats = rec.close()
        total_ns = time.perf_counter_ns() - t_start
    per_tick = stats["bytes"] / ticks
    return {"ticks": ticks, "messages": stats["messages"], "dropped": stats["dropped"],
            "caller_us_per_tick": caller_ns / ticks / 1e3,
            "writer_us_per_tick": stats["writer_cpu_ns"] / ticks / 1e3,
            "writer_wall_us_per_tick": total_ns / ticks / 1e3,
            "bytes_per_tick": per_tick,
            "mb_per_hour": per_tick * rate_hz * 3600 / 1e6}


# ---------------------------------------------------------------------- main
def run_bench(cfg: Config, quick: bool, skip_sitl: bool = False) -> dict[str, Any]:
    """Every figure (module docstring), with the machine's load average at the start and the end."""
    res = _run_bench(cfg, quick, skip_sitl)
    res["load_end"] = list(os.getloadavg())
    return res


def _run_bench(cfg: Config, quick: bool, skip_sitl: bool) -> dict[str, Any]:
    n = 500 if quick else 3000
    res: dict[str, Any] = {"quick": quick, "config": cfg.source, "rate_hz": cfg.controller.rate_hz,
                           "substeps": cfg.controller.substeps, "cpu_count": os.cpu_count(),
                           "load_start": list(os.getloadavg())}
    poses = _closed_loop_states(cfg, n)
    step = {kind: bench_control_step(cfg, kind, poses) for kind in KINDS}
    from auvftc.service.core.controller import PaperController

    res["rbf_size"] = PaperController(cfg).rbf.size
    res["control_step_us"] = {**step["paper"], "baselines": {"dsc": step["dsc"], "pid": step["pid"]}}
    res["control_step_by_rbf"] = bench_rbf_sizes(cfg, poses[: n // 3])
    res["tick_us"] = bench_tick(cfg, poses)  # back to back (the figure the targets refer to)
    res["tick_us_paced"] = bench_tick(cfg, poses, pause_s=TICK_PAUSE_S)  # idle between ticks

    paper = config_mod.load(str(config_mod.preset_dir() / "paper_table3.yaml"))
    sim = {"config": bench_simulate(cfg, 20.0 if quick else 120.0),
           "paper_table3": bench_simulate(paper, 2.0 if quick else 10.0)}
    res["simulate"] = sim
    res["simulate_speedup"] = sim["config"]["speedup"]
    res["simulate_speedup_paper"] = sim["paper_table3"]["speedup"]

    rb = bench_recorder(ticks=1000 if quick else 5000, rate_hz=cfg.controller.rate_hz)
    res["recorder"] = rb
    res["recorder_us_per_tick"] = rb["caller_us_per_tick"]
    res["recorder_writer_us_per_tick"] = rb["writer_us_per_tick"]
    res["log_bytes_per_sim_hour"] = rb["bytes_per_tick"] * cfg.controller.rate_hz * 3600
    res.update(bench_campaign(cfg, quick))

    null_keys = ("loop_lateness_ms", "missed_deadlines", "latency_ms", "lockstep_speedup", "peak_rss_mb",
                 "live_us_per_tick")
    if skip_sitl:
        res.update(dict.fromkeys(null_keys))
        res["reason"] = "--skip-sitl"
        return res
    rt_s = 5.0 if quick else 60.0
    # the SITL figures use the SITL mission config (noise-free paper example): what is timed is
    # the loop, the link and the processes, not the tuning
    scfg = config_mod.load(str(config_mod.preset_dir() / "sitl_paper.yaml"))
    res["sitl_config"] = scfg.source
    with tempfile.TemporaryDirectory() as tmp:
        try:
            rt = {f"{int(hz)}hz": bench_realtime(scfg, hz, rt_s, tmp) for hz in (50.0, 200.0)}
            res["realtime"] = rt
            first = rt["50hz"]
            res["loop_lateness_ms"] = first["loop_lateness_ms"]
            res["missed_deadlines"] = first["missed_deadlines"]
            res["latency_ms"] = first["latency_ms"]
            rss = [r["peak_rss_mb"].get("run") for r in rt.values() if r["peak_rss_mb"].get("run")]
            res["peak_rss_mb"] = max(rss) if rss else None
            ls_s = 20.0 if quick else 120.0
            summary, wall = _sitl(_sitl_config(scfg, scfg.controller.rate_hz, tmp), ls_s, True,
                                  str(Path(tmp) / "logs_lockstep"))
            loop_wall = summary["service"]["tracking_wall_s"]
            res["lockstep"] = {"sim_s": ls_s, "wall_s": wall, "loop_wall_s": loop_wall, "ticks": summary.get("ticks")}
            res["lockstep_speedup"] = ls_s / loop_wall
            res["lockstep_speedup_with_startup"] = ls_s / wall
            lv = bench_live(_sitl_config(scfg, 50.0, tmp), rt_s, str(Path(tmp) / "logs_live"))
            res["live"] = lv
            res["live_us_per_tick"] = lv["live_us_per_tick"]
        except (RuntimeError, CommandError, subprocess.TimeoutExpired, KeyError, ValueError) as exc:
            for k in null_keys:
                res.setdefault(k, None)
            res["reason"] = f"SITL run failed: {exc}"
    return res


def _fmt(res: dict[str, Any]) -> str:
    def q(d: dict[str, Any] | None, unit: str) -> str:
        if not d:
            return "n/a"
        return "  ".join(f"{k} {d[k]:.3g} {unit}" for k in ("p50", "p99", "max") if k in d)

    cs = res["control_step_us"]
    lines = [f"auvftc bench ({res['config']}, {res['rate_hz']:g} Hz, substeps {res['substeps']}, "
             f"RBF N = {res['rbf_size']}{', quick' if res['quick'] else ''})",
             f"  control step paper   {q(cs, 'us')}"]
    for k, v in cs["baselines"].items():
        lines.append(f"  control step {k:<7} {q(v, 'us')}")
    for size, v in (res.get("control_step_by_rbf") or {}).items():
        lines.append(f"  control step N={size:<4}  {q(v, 'us')}")
    lines.append(f"  full tick            {q(res['tick_us'], 'us')}")
    if res.get("tick_us_paced"):
        lines.append(f"  full tick, paced     {q(res['tick_us_paced'], 'us')}")
    lines.append(f"  simulate             {res['simulate_speedup']:.1f}x real time (paper 1 kHz: "
                 f"{res['simulate_speedup_paper']:.1f}x)")
    lines.append(f"  recorder             {res['recorder_us_per_tick']:.0f} us/tick caller, "
                 f"{res['recorder_writer_us_per_tick']:.0f} us/tick recorder process CPU, "
                 f"{res['log_bytes_per_sim_hour'] / 1e6:.1f} MB per simulated hour")
    if res.get("campaign_runs_per_s"):
        rps, ovh = res["campaign_runs_per_s"], res["campaign_overhead"]
        lines.append(f"  campaign             {rps['1']:.2f} / {rps['2']:.2f} runs/s on 1 / 2 workers "
                     f"({res['campaign_scaling_2w']:.2f}x); overhead {ovh['1']:.1%} / {ovh['2']:.1%}")
    for name, r in (res.get("realtime") or {}).items():
        lines.append(f"  realtime {name:<6}      lateness {q(r['loop_lateness_ms'], 'ms')}; missed "
                     f"{r['missed_deadlines']}; latency {q(r['latency_ms'], 'ms')}")
    if res.get("lockstep_speedup"):
        lines.append(f"  lockstep SITL        {res['lockstep_speedup']:.1f}x real time "
                     f"({res['lockstep_speedup_with_startup']:.1f}x with process start-up)")
    if res.get("live"):
        lv = res["live"]
        lines.append(f"  live view 50 Hz      {lv.get('live_us_per_tick') or 0:.3g} us/tick (reader thread); missed "
                     f"{lv.get('missed_deadlines')}; lateness {q(lv.get('loop_lateness_ms'), 'ms')}; client got "
                     f"{lv.get('received')} messages" if lv.get("live_us_per_tick") is not None
                     else f"  live view            n/a: {lv.get('reason')}")
    if res.get("peak_rss_mb"):
        lines.append(f"  service peak RSS     {res['peak_rss_mb']:.0f} MB")
    if res.get("reason"):
        lines.append(f"  (not measured: {res['reason']})")
    return "\n".join(lines)


def _get(res: dict[str, Any], *path: str) -> Any:
    for k in path:
        if not isinstance(res, dict) or res.get(k) is None:
            return None
        res = res[k]
    return res


def report_markdown(res: dict[str, Any]) -> str:
    """The figures of one bench result against the targets of the performance issue, as a
    Markdown table (``--report``): every number comes from ``res``; "met?" is computed."""
    def row(name: str, measured: str, target: str, ok: bool | None) -> str:
        return f"| {name} | {measured} | {target} | {'n/a' if ok is None else 'yes' if ok else 'no'} |"

    def within(v: Any, limit: float) -> bool | None:
        return None if v is None else v <= limit

    def both(*oks: bool | None) -> bool | None:
        return None if any(o is None for o in oks) else all(oks)

    cs, tick = res["control_step_us"], res["tick_us"]
    rt50, rt200 = _get(res, "realtime", "50hz"), _get(res, "realtime", "200hz")
    load0, load1 = res["load_start"][0], res["load_end"][0]
    quick = " --quick" if res["quick"] else ""
    lines = [f"`auvftc bench{quick}` on {Path(res['config']).name} ({res['rate_hz']:g} Hz, "
             f"substeps {res['substeps']}, RBF N = {res['rbf_size']}), {res['cpu_count']} CPUs, load average "
             f"(1 min) {load0:.2f} at the start, {load1:.2f} at the end. Generated by `--report`: no number "
             "here is copied by hand.", "",
             "| figure | measured | target | met? |", "|---|---|---|---|"]
    lines.append(row("control step paper p50 / p99", f"{cs['p50']:.1f} / {cs['p99']:.1f} µs (dsc p50 "
                     f"{cs['baselines']['dsc']['p50']:.1f}, pid {cs['baselines']['pid']['p50']:.1f})",
                     "25 / 60 µs", both(within(cs["p50"], 25), within(cs["p99"], 60))))
    paced = res.get("tick_us_paced")
    lines.append(row("full tick (parse → tick → encode → record) p50 / p99",
                     f"{tick['p50']:.0f} / {tick['p99']:.0f} µs"
                     + (f" (paced: {paced['p50']:.0f} / {paced['p99']:.0f} µs)" if paced else ""),
                     "p50 150 µs, p99 1 ms", both(within(tick["p50"], 150), within(tick["p99"], 1000))))
    lines.append(row(f"offline simulate, {Path(res['config']).name}", f"{res['simulate_speedup']:.1f}× real time",
                     "300×", res["simulate_speedup"] >= 300))
    lines.append(row("offline simulate, paper_table3 at 1 kHz", f"{res['simulate_speedup_paper']:.1f}×", "30×",
                     res["simulate_speedup_paper"] >= 30))
    ls = res.get("lockstep_speedup")
    lines.append(row("lockstep SITL over UDP (control loop)",
                     "n/a" if ls is None else f"{ls:.1f}× ({res['lockstep_speedup_with_startup']:.1f}× with both "
                     "start-ups and the summary)", "40×", None if ls is None else ls >= 40))
    for name, r, p99 in (("50 Hz", rt50, 1.0), ("200 Hz", rt200, None)):
        late, missed = _get(r, "loop_lateness_ms"), _get(r, "missed_deadlines")
        dur, compute = _get(r, "duration_s"), _get(r, "compute_us", "p50")
        measured = ("n/a" if late is None else f"lateness p50 / p99 / max {late['p50']:.2f} / {late['p99']:.2f} / "
                    f"{late['max']:.1f} ms; missed {missed} in {dur:g} s; compute p50 "
                    + ("n/a" if compute is None else f"{compute:.0f} µs"))
        target = ("p99 1 ms, 0 missed in 60 s" if p99 else "0 missed in 60 s")
        ok = None if late is None else (missed == 0 and dur >= 60 and (p99 is None or late["p99"] <= p99))
        lines.append(row(f"realtime {name} SITL", measured, target, ok))
    for name, r in (("50 Hz", rt50), ("200 Hz", rt200)):
        lat, sched = _get(r, "latency_ms"), _get(r, "schedule")
        measured = "n/a" if lat is None else (
            f"{lat['p50']:.2f} / {lat['p99']:.2f} ms from the log's raw frames"
            + (f"; {sched['pose_ticks']} of {r['ticks']} ticks started by a pose" if sched else ""))
        lines.append(row(f"pose arrival → setpoint sent, {name} p50 / p99", measured, "p50 2 ms",
                         None if lat is None else lat["p50"] <= 2.0))
    lines.append(row("recorder on the loop's thread", f"{res['recorder_us_per_tick']:.1f} µs per tick (the recorder "
                     f"process: {res['recorder_writer_us_per_tick']:.0f} µs of CPU per tick)",
                     "a non-blocking hand-off", None))
    lv = res.get("live")
    if lv and lv.get("live_us_per_tick") is not None:
        lines.append(row("live view, a client on a typical layout", f"{lv['live_us_per_tick']:.1f} µs per tick, "
                         f"{lv.get('missed_deadlines')} missed deadlines, {lv.get('received')} messages received",
                         "≤ 50 µs, 0 missed", both(within(lv["live_us_per_tick"], 50),
                                                   lv.get("missed_deadlines") == 0)))
    if res.get("campaign_runs_per_s"):
        rps, ovh = res["campaign_runs_per_s"], res["campaign_overhead"]
        lines.append(row("campaign runs per second, 1 / 2 workers", f"{rps['1']:.2f} / {rps['2']:.2f} "
                         f"({res['campaign_scaling_2w']:.2f}×); overhead {ovh['1']:.1%} / {ovh['2']:.1%}",
                         "≥ 1.7×, ≤ 5 %", both(res["campaign_scaling_2w"] >= 1.7, max(ovh.values()) <= 0.05)))
    lines.append(row("log size per simulated hour (no raw frames)", f"{res['log_bytes_per_sim_hour'] / 1e6:.0f} MB",
                     "", None))
    if res.get("peak_rss_mb"):
        lines.append(row("service peak RSS", f"{res['peak_rss_mb']:.0f} MB", "", None))
    lines += ["", "Control step against the RBF size (paper controller):", "",
              "| RBF centres N | p50 | p99 |", "|---|---|---|"]
    lines += [f"| {n} | {v['p50']:.1f} µs | {v['p99']:.1f} µs |" for n, v in res["control_step_by_rbf"].items()]
    if res.get("reason"):
        lines += ["", f"Not measured: {res['reason']}."]
    return "\n".join(lines) + "\n"


def write_report(path: str | Path, res: dict[str, Any]) -> None:
    """``report_markdown`` into ``path``: between its markers if it has them, else the whole file."""
    p = Path(path)
    table = report_markdown(res)
    text = p.read_text(encoding="utf-8") if p.exists() else ""
    head, sep, rest = text.partition(REPORT_BEGIN + "\n")
    _, sep2, tail = rest.partition(REPORT_END)
    if sep and sep2:
        p.write_text(f"{head}{REPORT_BEGIN}\n{table}{REPORT_END}{tail}", encoding="utf-8")
    else:
        p.write_text(table, encoding="utf-8")


def main(args: argparse.Namespace) -> int:
    from auvftc.config import load_config

    cfg = load_config(args)
    res = run_bench(cfg, args.quick, getattr(args, "skip_sitl", False))
    if getattr(args, "report", None):
        write_report(args.report, res)
    print(json.dumps(res) if args.json else _fmt(res), flush=True)
    return 0
