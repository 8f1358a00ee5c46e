"""``bench_campaign``: the campaign engine's throughput, scaling and overhead on 1 and 2 local Dask
workers, with and without the accelerator (``auvftc bench``'s ``campaign_*`` figures)."""

from __future__ import annotations

import dataclasses
import io
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from auvftc import config as config_mod

CAMPAIGN_REPS = 3  # repetitions of each worker count (1 with --quick): the medians are reported
SUITE = "campaigns/comparison.yaml"  # under the presets: the controller comparison's suite
PLAIN = {"AUVFTC_NO_JIT": "1"}  # the workers' environment without the accelerator


def bench_campaign(quick: bool) -> dict[str, Any]:
    """``campaign_runs_per_s`` with 1 and 2 local Dask workers on the comparison suite
    (:data:`SUITE`: its scenarios, controllers and gains, one noise seed, every run shortened to
    20 s, 2 s with --quick) through the campaign's own path (``run_campaign``: tasks of several
    runs, rows to a CSV), and the overhead (scheduling, serialisation, the gaps between tasks, the
    idle tail) as a fraction of the runs' own simulate time: (workers x wall - sum of run times) /
    sum of run times; ``idle_tail`` the part of it after each worker's last run (the end of a
    finite batch, not a cost per run). ``campaign_engine_cpu``: the CPU time of this process
    (client and scheduler), the nannies and the workers beyond the runs' own, as a fraction of
    the runs' CPU time (what the machinery costs, whatever else the machine runs). Each worker
    count is measured :data:`CAMPAIGN_REPS` times, 1 and 2 workers alternately on two clusters
    started once (each warmed up: imports, the compiled plant loaded, one run; not timed); the
    keys hold the medians (``campaign_scaling_2w`` the median of the repetitions' 2-over-1
    ratios), ``campaign_repetitions`` every repetition.

    Those keys are the workers as ``auvftc campaign`` starts them (the accelerator on when this
    process has it; ``campaign_accelerator``: what their warm-up found). With the accelerator
    on, the same again on workers without it (``AUVFTC_NO_JIT=1``): ``campaign_plain``
    (``runs_per_s``, ``scaling_2w``, ``overhead``, ``engine_cpu``, ``repetitions``)."""
    try:
        from auvftc.tools import campaign as cp
    except ImportError as exc:  # pragma: no cover - the campaign module imports nothing optional at top level
        return {"campaign_runs_per_s": None, "campaign_reason": str(exc)}
    try:
        import distributed  # noqa: F401
    except ImportError:
        return {"campaign_runs_per_s": None, "campaign_reason": "dask is not installed (extra: campaign)"}
    from auvftc import jit

    sim_s, reps = (2.0, 1) if quick else (20.0, CAMPAIGN_REPS)
    specs, source = suite_runs(sim_s)
    out: dict[str, Any] = {"campaign_suite": {"source": source, "runs": len(specs), "sim_s": sim_s}}
    default = _measure(cp, specs, sim_s, reps, None)
    if "reason" in default:
        return {"campaign_runs_per_s": None, "campaign_reason": default["reason"]}
    out.update({"campaign": default["per"], "campaign_runs_per_s": default["runs_per_s"],
                "campaign_scaling_2w": default["scaling_2w"], "campaign_overhead": default["overhead"],
                "campaign_engine_cpu": default["engine_cpu"], "campaign_repetitions": default["repetitions"],
                "campaign_accelerator": default["accelerator"]})
    if jit.ENABLED:
        plain = _measure(cp, specs, sim_s, reps, PLAIN)
        out["campaign_plain"] = {k: v for k, v in plain.items() if k != "per"}
    return out


def suite_runs(sim_s: float) -> tuple[list[Any], str]:
    """The runs of :data:`SUITE` (every controller, seed 0, each run ``sim_s`` long, its steady
    window from 0) and the suite's file."""
    from auvftc.tools import campaign as cp

    suite = cp.load_suite(config_mod.preset_dir() / SUITE)
    short = {"simulation.duration_s": sim_s, "simulation.steady_from_s": 0.0}
    scenarios = [dataclasses.replace(sc, cfg=config_mod.replace(sc.cfg, **short),
                                     gains={c: (f, config_mod.replace(g, **short)) for c, (f, g) in sc.gains.items()})
                 for sc in suite.scenarios]
    return cp.expand(suite, suite.controllers, 1, 1, scenarios), suite.source


def _measure(cp: Any, specs: list[Any], sim_s: float, reps: int, env: dict[str, str] | None) -> dict[str, Any]:
    """The figures of :func:`bench_campaign` on 1 and 2 workers with ``env``."""
    runs = len(specs)
    engines: dict[int, Any] = {}
    pids: dict[int, list[int]] = {}
    repetitions: list[dict[str, Any]] = []
    try:
        for k in (1, 2):
            eng = engines[k] = cp.Engine(workers=k, env=env)
            eng.client.run(cp.execute_run, specs[0].cfg)  # on every worker
            # this process, the workers, the nannies (a local cluster's nannies live in this process:
            # each process counted once)
            pids[k] = list(dict.fromkeys([os.getpid(), *eng.client.run(os.getpid).values(),
                                          *eng.client.run(os.getpid, nanny=True).values()]))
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
                        return {"reason": f"a bench run failed: {errors[0]}"}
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
        accelerator = engines[2].accelerator
    finally:
        for eng in reversed(engines.values()):  # the last started first: each restores the log level it found
            eng.close()
    per = {k: {f: _median([r[k][f] for r in repetitions]) for f in repetitions[0][k]} for k in ("1", "2")}
    return {"per": per, "runs_per_s": {k: v["runs_per_s"] for k, v in per.items()},
            "scaling_2w": float(np.median([r["scaling_2w"] for r in repetitions])),
            "overhead": {k: v["overhead"] for k, v in per.items()},
            "engine_cpu": {k: v["engine_cpu"] for k, v in per.items()},
            "repetitions": repetitions, "accelerator": accelerator}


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
