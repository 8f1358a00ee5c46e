"""``bench_offline``: the offline engine's figures of ``auvftc bench``: simulate speed-ups with the
accelerator (this process, the compiled plant loaded before the clock starts) and without it (a
child process with ``AUVFTC_NO_JIT=1``, the same configs), and the accelerator's start-up costs
(:func:`auvftc.jit.start_times`).

``python -m auvftc.tools.reports.bench_offline`` is that child: it reads a pickled
``(config, quick)`` on stdin and prints :func:`simulate_figures` as one JSON line."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import time
from typing import Any

from auvftc import config as config_mod
from auvftc import jit
from auvftc.schema import Config


def bench_simulate(cfg: Config, duration_s: float) -> dict[str, Any]:
    """Simulated seconds per wall second of one ``missions.offline.run`` of ``cfg`` (``speedup``), and
    per CPU second of this thread (``speedup_cpu``: what the code costs, without the time a loaded
    machine keeps it waiting for a core), with both per control tick (``us_per_tick``,
    ``cpu_us_per_tick``)."""
    from auvftc.missions.offline import run

    c = config_mod.replace(cfg, **{"simulation.duration_s": duration_s})
    t0, cpu0 = time.perf_counter(), time.thread_time()
    run(c)
    wall, cpu = time.perf_counter() - t0, time.thread_time() - cpu0
    ticks = round(duration_s * cfg.controller.rate_hz)
    return {"sim_s": duration_s, "wall_s": wall, "speedup": duration_s / wall, "cpu_s": cpu,
            "speedup_cpu": duration_s / cpu, "us_per_tick": wall / ticks * 1e6, "cpu_us_per_tick": cpu / ticks * 1e6,
            "rate_hz": cfg.controller.rate_hz, "config": cfg.source}


def simulate_figures(cfg: Config, quick: bool) -> dict[str, Any]:
    """``{"config", "paper_table3"}``: :func:`bench_simulate` of the bench config (120 s, 20 s
    quick) and of paper_table3.yaml at 1 kHz (10 s, 2 s quick), in this process, with
    ``accelerator`` (:func:`auvftc.jit.status`). Each config runs one tick first: what a process
    does once (imports, the memoised tables of ``adaptation.phi_max`` and the thruster maps: 55 ms
    in a fresh process on vehicle_realistic, 9 us a tick of a 120 s run) is start-up, not a tick's cost,
    and the bench process has done it already (its control-step figures) where the child without
    the accelerator had not."""
    from auvftc.missions.offline import run

    if jit.ENABLED:
        from auvftc.sim_bridge.vehicle import warm_up

        warm_up()  # the cache's load (or the compile) is a start-up cost, reported apart
    paper = config_mod.load(str(config_mod.preset_dir() / "paper_table3.yaml"))
    for c in (cfg, paper):
        run(config_mod.replace(c, **{"simulation.duration_s": 1.0 / c.controller.rate_hz}))
    return {"config": bench_simulate(cfg, 20.0 if quick else 120.0),
            "paper_table3": bench_simulate(paper, 2.0 if quick else 10.0), "accelerator": jit.status()}


def plain_simulate_figures(cfg: Config, quick: bool, timeout: float = 600.0) -> dict[str, Any]:
    """:func:`simulate_figures` in a child process without the accelerator (``AUVFTC_NO_JIT=1``)."""
    env = {**os.environ, "AUVFTC_NO_JIT": "1"}
    p = subprocess.run([sys.executable, "-m", "auvftc.tools.reports.bench_offline"], input=pickle.dumps((cfg, quick)),
                       env=env, capture_output=True, timeout=timeout, check=False)
    if p.returncode != 0:
        raise RuntimeError(f"the simulate bench without the accelerator failed: {p.stderr.decode()[-2000:]}")
    return json.loads(p.stdout.decode().splitlines()[-1])


def offline_figures(cfg: Config, quick: bool) -> dict[str, Any]:
    """The bench's offline keys: ``simulate`` (+ ``simulate_speedup``, ``simulate_speedup_paper``)
    as the process runs (with the accelerator when it has it), ``simulate_plain`` (the same
    without it; None when this process has no accelerator: then ``simulate`` is that), and
    ``accelerator`` (``status``, ``import_s``, ``compile_s``: a cold cache, ``cached_s``: loaded)."""
    sim = simulate_figures(cfg, quick)
    res: dict[str, Any] = {"simulate": sim, "simulate_speedup": sim["config"]["speedup"],
                           "simulate_speedup_paper": sim["paper_table3"]["speedup"], "simulate_plain": None}
    if jit.ENABLED:
        res["simulate_plain"] = plain_simulate_figures(cfg, quick)
    res["accelerator"] = jit.start_times()
    return res


if __name__ == "__main__":
    cfg, quick = pickle.loads(sys.stdin.buffer.read())
    print(json.dumps(simulate_figures(cfg, quick)), flush=True)
