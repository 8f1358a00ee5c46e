"""One offline run on a Dask worker (a pure function of its resolved config): its metrics and
figures, or the error it raised as its result."""

from __future__ import annotations

import math
import os
import socket
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auvftc.schema import Config
from auvftc.tools.campaign.results import figures


def worker_name() -> str:
    """The Dask worker's address, else host:pid."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def warm_up() -> dict[str, Any]:
    """On a worker before its first run: import the offline engine and load the compiled plant
    (:func:`auvftc.sim_bridge.vehicle.warm_up`: from the disk cache, compiled into it only when
    the cache has no entry for this code). ``{"worker", "accelerator", "s", "compiled",
    "loaded"}``: ``auvftc.jit.status()``, how long it took, and how many compiled functions this
    process compiled and loaded from the cache (``auvftc.jit.stats()``)."""
    t0 = time.perf_counter()
    from auvftc import jit
    from auvftc.missions import offline  # noqa: F401  (imported here, not in the first run)
    from auvftc.sim_bridge.vehicle import warm_up as plant_warm_up

    if jit.ENABLED:
        plant_warm_up()
    stats = jit.stats().values()
    return {"worker": worker_name(), "accelerator": jit.status(), "s": time.perf_counter() - t0,
            "compiled": sum(int(st["misses"]) for st in stats), "loaded": sum(int(st["hits"]) for st in stats)}


def execute_runs(runs: Sequence[tuple[Config, str | None]]) -> list[dict[str, Any]]:
    """Several runs in one task, one after the other: one result per run (:func:`execute_run`)."""
    return [execute_run(cfg, log) for cfg, log in runs]


def execute_run(cfg: Config, log_path: str | None = None) -> dict[str, Any]:
    """One offline run on a worker: ``{"metrics", "error", "wall_s", "cpu_s", "t_end", "worker", "log"}``. Never
    raises for the run's own failures: the error text is the result."""
    t0, cpu0 = time.perf_counter(), time.thread_time()
    out: dict[str, Any] = {"worker": worker_name(), "log": log_path or "", "metrics": None, "error": ""}
    try:
        from auvftc.missions import offline as simulate

        recorder = None
        if log_path:
            from auvftc.service.io.recorder import Recorder

            Path(log_path).parent.mkdir(parents=True, exist_ok=True)
            recorder = Recorder(cfg.recorder, cfg, run_name="campaign", path=Path(log_path),
                                synchronous=True)  # offline: inline, as simulate --out
        try:
            res = simulate.run(cfg, recorder)
        finally:
            if recorder is not None:
                recorder.close()
        out["metrics"] = res.metrics
        figs = figures(res.metrics)
        if figs["pos_rmse"] is None or not math.isfinite(figs["pos_rmse"]):
            out["error"] = "no finite steady position RMSE (diverged, or the steady window is empty)"
    except Exception as exc:  # the row records it; the campaign goes on
        out["error"] = _error_text(exc)
    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.thread_time() - cpu0  # cpu_s, t_end: not in the row (the bench's figures)
    out["t_end"] = time.time()
    return out


def _error_text(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    return (text[:400] + where).strip()
