"""Where the runs go: a Dask client (a local cluster of single-threaded worker processes, or an
existing scheduler), the runs handed out a task of one or more at a time (:class:`Chunker`),
rows written as they finish, a progress bar on a terminal."""

from __future__ import annotations

import contextlib
import math
import os
import queue
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.tools.campaign.draws import RunSpec
from auvftc.tools.campaign.execute import execute_run, execute_runs, warm_up
from auvftc.tools.campaign.results import Results, metric_columns, result_row

TASK_RETRIES = 1  # a run that raised inside Dask itself (execute_run catches its own errors)


class Progress:
    """``runs done/total, failures, ETA`` on stderr, only when it is a terminal."""

    def __init__(self, total: int, label: str = "campaign", stream: Any = None):
        self.stream = stream or sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.total, self.label = total, label
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self._last = 0.0

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        now = time.monotonic()
        if self.enabled and (now - self._last > 0.2 or self.done == self.total):
            self._last = now
            rate = self.done / max(now - self.t0, 1e-9)
            eta = (self.total - self.done) / rate if rate > 0 else 0.0
            width = 30
            fill = int(width * self.done / max(self.total, 1))
            self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} runs, "
                              f"{self.failed} failed, ETA {int(eta // 60)}:{int(eta % 60):02d} ")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            self.stream.write("\n")
            self.stream.flush()


def _dask():
    from auvftc import extras

    extras.require("campaign", "auvftc campaign")
    import distributed

    return distributed


class Completions:
    """Futures in the order they finish, also those added while iterating (as
    ``distributed.as_completed``, whose iterator polls every 100 ms and can miss a wake-up: the
    last result of a campaign could come up to 100 ms late). Each future's done callback puts it
    on a queue the iterator blocks on."""

    def __init__(self, futures: Iterable[Any] = ()):
        self.done: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.pending = 0
        for fut in futures:
            self.add(fut)

    def add(self, fut: Any) -> None:
        self.pending += 1
        fut.add_done_callback(self.done.put)

    def __iter__(self) -> Iterator[Any]:
        while self.pending:
            fut = self.done.get()
            self.pending -= 1
            yield fut


# Dask settings of the local cluster (an existing scheduler's workers keep their own): the runs are
# CPU-bound Python, so every periodic callback of a worker takes the GIL from its run.
LOCAL_DASK_CONFIG = {
    "distributed.worker.profile.enabled": False,  # the statistical profiler samples the run's stack every 10 ms
    "distributed.admin.tick.interval": "1s",  # event loop health check, default 20 ms
    "distributed.worker.memory.monitor-interval": "1s",  # memory limits check, default 100 ms
    "distributed.admin.system-monitor.interval": "5s",  # CPU / memory / network samples, default 500 ms
}


class Engine:
    """A Dask client: a LocalCluster (``workers`` single-threaded processes; ``env``: environment
    variables set in them) or ``scheduler``. The workers are warmed up once started
    (:meth:`warm_up`)."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 env: dict[str, str] | None = None):
        distributed = _dask()
        self.cluster = None
        self._threads, self._threads_at = 1, -math.inf
        if scheduler:
            try:
                self.client = distributed.Client(scheduler, timeout="30s")
            except (OSError, TimeoutError) as exc:
                raise CommandError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        else:
            import logging
            import warnings

            import dask

            dask.config.set(LOCAL_DASK_CONFIG)
            n = workers or os.cpu_count() or 1
            with warnings.catch_warnings():  # the HTTP server (no dashboard) moves off a port in use: no matter
                warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
                self.cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                        dashboard_address=None, silence_logs=logging.ERROR,
                                                        env=env)
            self.client = distributed.Client(self.cluster)
        self.warmed: list[dict[str, Any]] = []
        self.warm_up()

    def warm_up(self) -> list[dict[str, Any]]:
        """Every worker's :func:`execute.warm_up` (imports, the compiled plant loaded), one worker
        first: with a cold cache it compiles the plant into it (a local cluster's workers share
        that cache; on a cluster of several machines, each machine's first worker compiles), and
        the others then load it from the disk instead of compiling it too. Returns (and keeps in
        :attr:`warmed`) their reports, the first worker's first."""
        try:
            workers = sorted(self.client.scheduler_info(n_workers=-1)["workers"])
        except (OSError, TimeoutError):  # the scheduler is gone: run_campaign's outcome() says so
            return self.warmed
        if workers:
            try:
                first = self.client.submit(warm_up, workers=workers[:1], allow_other_workers=False,
                                           pure=False).result()
                rest = [self.client.submit(warm_up, workers=[w], allow_other_workers=False, pure=False)
                        for w in workers[1:]]
                self.warmed = [first, *self.client.gather(rest)]
            except Exception as exc:  # an import or compile error there would fail every run
                raise CommandError(f"warming up the Dask workers failed: {type(exc).__name__}: {exc}") from None
        return self.warmed

    @property
    def accelerator(self) -> dict[str, Any]:
        """What the warm-up found: each worker's ``accelerator`` (``auvftc.jit.status()``), how many
        compiled the plant and in how long at most (0 and the load time when the cache had it)."""
        w = self.warmed
        return {"workers": len(w), "status": sorted({r["accelerator"] for r in w}),
                "compiled_on": sum(1 for r in w if r["compiled"]), "warm_up_s": max((r["s"] for r in w), default=0.0)}

    def threads(self, max_age_s: float = 0.0) -> int:
        """The cluster's worker threads (at least 1); a count at most ``max_age_s`` old is reused."""
        now = time.monotonic()
        if now - self._threads_at > max_age_s:
            with contextlib.suppress(OSError, TimeoutError):  # the scheduler is gone: outcome() says so
                self._threads = max(1, sum(self.client.nthreads().values()))
            self._threads_at = now
        return self._threads

    def submit(self, cfg: Config, log_path: str | None = None, key: str | None = None) -> Any:
        """One run as a task (``key``: its name on the scheduler; default a fresh one); its result
        is the run's result."""
        kw = {"key": key} if key else {}
        return self.client.submit(execute_run, cfg, log_path, retries=TASK_RETRIES, pure=False, **kw)

    def submit_runs(self, runs: Sequence[tuple[Config, str | None]], key: str) -> Any:
        """Several runs ``(config, log path)`` as one task; its result is the list of their results."""
        return self.client.submit(execute_runs, list(runs), retries=TASK_RETRIES, pure=False, key=key)

    def as_completed(self, futures: Iterable[Any] = ()) -> Completions:
        return Completions(futures)

    def outcome(self, fut: Any) -> Any:
        """The result of a future (a run's result; a list of them for :meth:`submit_runs`), or one
        error result (a dict) if the engine gave up on it."""
        try:
            return fut.result()
        except Exception as exc:  # KilledWorker (lost too often), CancelledError, ...
            if self.client.status not in ("running", "connecting"):
                raise CommandError(f"lost the Dask scheduler: {exc}") from None
            name = type(exc).__name__
            what = "worker lost while running it, too many times" if name == "KilledWorker" else "engine error"
            return {"metrics": None, "error": f"{what}: {name}: {exc}"[:500], "wall_s": None, "worker": ""}

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


CHUNK_S = 2.0  # a task takes consecutive runs up to about this long [s] (:class:`Chunker`)


class Chunker:
    """The pending runs, handed out a task at a time: several short runs per task so the
    per-task cost (scheduling, the task's messages, the gap between tasks on a worker: ~9 ms of
    CPU on client, scheduler and worker together) is paid once for them. A task takes the next
    run and the runs after it, as many as :data:`CHUNK_S` holds, each run at the mean time per
    simulated second of its scenario and controller's finished runs (for a pair with none yet, of
    the slowest pair), and at most ``remaining / (2 x threads)`` (so the last tasks are single
    runs and no worker idles long at the end). Until a run has finished, one run per task."""

    def __init__(self, specs: Iterable[RunSpec], chunk_s: float = CHUNK_S):
        self.pending = list(specs)[::-1]  # the next run at the end
        self.chunk_s = chunk_s
        self.seen: dict[tuple[str, str], tuple[float, float]] = {}  # (scenario, controller) -> wall s, sim s
        self.solo: set[str] = set()  # run ids to run alone (their task failed in the engine)

    def __len__(self) -> int:
        return len(self.pending)

    def learn(self, spec: RunSpec, result: dict[str, Any]) -> None:
        """A finished run's time, for the size of the next tasks of its pair."""
        wall = result.get("wall_s")
        if spec.cfg is None or result.get("error") or not wall:
            return
        key = (spec.scenario, spec.controller)
        w, t = self.seen.get(key, (0.0, 0.0))
        self.seen[key] = (w + wall, t + spec.cfg.simulation.duration_s)

    def requeue_alone(self, specs: Sequence[RunSpec]) -> None:
        """Runs back at the head of the queue, each to go in a task of its own."""
        self.solo.update(s.run_id for s in specs)
        self.pending.extend(reversed(specs))

    def take(self, threads: int) -> list[RunSpec]:
        head = self.pending.pop()
        chunk = [head]
        if not self.seen or head.run_id in self.solo:
            return chunk
        slowest = max(w / t for w, t in self.seen.values())  # wall s per simulated s

        def cost(spec: RunSpec) -> float:
            seen = self.seen.get((spec.scenario, spec.controller))
            return (seen[0] / seen[1] if seen else slowest) * spec.cfg.simulation.duration_s

        cap = math.ceil((len(self.pending) + 1) / (2 * max(threads, 1)))
        budget = self.chunk_s - cost(head)
        while self.pending and len(chunk) < cap:
            nxt = self.pending[-1]
            if nxt.run_id in self.solo:
                break
            c = cost(nxt)
            if c > budget:
                break
            budget -= c
            chunk.append(self.pending.pop())
        return chunk


def run_campaign(engine: Engine, specs: Sequence[RunSpec], results: Results, *, logs_dir: Path | None,
                 retry_failed: bool = False, progress: Progress | None = None,
                 on_result: Callable[[RunSpec, dict[str, Any]], None] | None = None,
                 chunk_s: float = CHUNK_S) -> dict[str, int]:
    """Run every spec not already in ``results``; rows appended as runs finish. The runs go to
    the engine as tasks of one or more runs (:class:`Chunker`), two tasks per worker thread in
    flight (each worker has its next task at hand); a task the engine gave up on (a lost worker,
    too many times) is split into one task per run, and a single run it gives up on is a row
    with the error. ``on_result(spec, result)``: each run's result (the worker's dict) as its row
    is written."""
    done = results.done_ids(retry_failed)
    todo = [s for s in specs if s.run_id not in done]
    mcols = metric_columns()
    counts = {"runs": len(specs), "skipped": len(specs) - len(todo), "computed": 0, "failed": 0, "tasks": 0}
    prog = progress or Progress(len(todo))

    def record(spec: RunSpec, result: dict[str, Any]) -> None:
        row = result_row(spec, result, mcols)
        results.append(row)
        counts["computed"] += 1
        counts["failed"] += bool(row["error"])
        prog.update(bool(row["error"]))
        if on_result:
            on_result(spec, result)

    def log(spec: RunSpec) -> str | None:
        return str(logs_dir / f"{spec.scenario}-{spec.controller}-{spec.run_id}.mcap") if logs_dir else None

    for spec in todo:
        if spec.cfg is None:
            record(spec, {"error": spec.error, "worker": ""})
    queue = Chunker((s for s in todo if s.cfg is not None), chunk_s)
    futures: dict[Any, list[RunSpec]] = {}
    ac = engine.as_completed()

    def fill() -> None:
        threads = engine.threads(max_age_s=2.0)
        while queue and len(futures) < 2 * threads:
            chunk = queue.take(threads)
            key = f"auvftc-run-{chunk[0].run_id}" + (f"-x{len(chunk)}" if len(chunk) > 1 else "")
            fut = engine.submit_runs([(s.cfg, log(s)) for s in chunk], key)
            futures[fut] = chunk
            counts["tasks"] += 1
            ac.add(fut)

    try:
        fill()
        for fut in ac:
            chunk = futures.pop(fut)
            out = engine.outcome(fut)
            fut.release()
            if isinstance(out, list):
                for spec, result in zip(chunk, out):
                    queue.learn(spec, result)
                    record(spec, result)
            elif len(chunk) > 1:
                queue.requeue_alone(chunk)
            else:
                record(chunk[0], out)
            fill()
    finally:
        for fut in futures:
            fut.cancel()
        prog.close()
    return counts
