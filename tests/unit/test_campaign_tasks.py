"""How a campaign hands its runs to the engine: several consecutive short runs per task (``Chunker``,
each run costed at its own scenario and controller's rate), the same rows as one run per task, and
a task the engine gave up on split so that only the run that failed it gets an error row. The
engine here runs each task inline in this process (the integration tests run real Dask clusters)."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from auvftc.tools import campaign as cp

SUITE = """scenarios:
  - vehicle_realistic
  - {name: long, config: vehicle_realistic, set: {simulation.duration_s: 4}}
set: {simulation.duration_s: 2, simulation.steady_from_s: 0.5}
"""


class Done:
    """A finished task: its value, or the error the engine gave up with."""

    def __init__(self, value: Any = None, error: str = ""):
        self.value, self.error = value, error

    def release(self) -> None:
        pass

    def cancel(self) -> None:
        pass


class Completed:
    """``as_completed``: yields the added tasks in order, also those added while iterating."""

    def __init__(self) -> None:
        self.queue: deque[Done] = deque()

    def add(self, fut: Done) -> None:
        self.queue.append(fut)

    def __iter__(self) -> Iterator[Done]:
        while self.queue:
            yield self.queue.popleft()


class InlineEngine:
    """The engine interface run_campaign uses; a task whose runs include ``crash`` fails (as if
    that run killed its worker too often)."""

    def __init__(self, threads: int = 2, crash: Any = None):
        self.n, self.crash = threads, crash
        self.tasks: list[tuple[int, bool]] = []  # (runs, failed) per task
        self.configs: list[list[Any]] = []  # the configs of each task

    def threads(self, max_age_s: float = 0.0) -> int:
        return self.n

    def submit_runs(self, runs: list[tuple[Any, str | None]], key: str) -> Done:
        failed = any(cfg is self.crash for cfg, _ in runs)
        self.tasks.append((len(runs), failed))
        self.configs.append([cfg for cfg, _ in runs])
        return Done(error="KilledWorker: lost") if failed else Done(cp.execute_runs(runs))

    def as_completed(self) -> Completed:
        return Completed()

    def outcome(self, fut: Done) -> Any:
        return {"metrics": None, "error": fut.error, "wall_s": None, "worker": ""} if fut.error else fut.value


def specs_of(tmp_path: Path, seeds: int) -> list[cp.RunSpec]:
    suite = tmp_path / "suite.yaml"
    suite.write_text(SUITE)
    return cp.expand(cp.load_suite(suite), ["pid", "dsc"], seeds, 1)


def campaign(specs: list[cp.RunSpec], path: Path, engine: InlineEngine, chunk_s: float) -> dict[str, dict]:
    results = cp.Results(path, cp.row_columns(specs))
    try:
        counts = cp.run_campaign(engine, specs, results, logs_dir=None, chunk_s=chunk_s)
    finally:
        results.close()
    assert counts["computed"] == len(specs) and counts["tasks"] == len(engine.tasks)
    rows = {r["run_id"]: r for r in results.rows}
    assert len(rows) == len(results.rows) == len(specs)  # one row per run
    return rows


def without_times(row: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in row.items() if k != "wall_s"}


def test_consecutive_runs_share_a_task_within_the_time_budget(tmp_path: Path) -> None:
    specs = specs_of(tmp_path, 12)
    q = cp.Chunker(specs, chunk_s=1.1)
    first = q.take(threads=1)
    assert first == [specs[0]]  # nothing known about any pair yet: one run
    q.learn(first[0], {"wall_s": 0.1, "error": ""})  # 2 simulated s in 0.1 s: 0.05 s per simulated s
    q.learn(specs[1], {"wall_s": 0.3, "error": ""})  # a mean of 0.1 s per simulated s: 5 runs in 1.1 s
    q.learn(specs[2], {"wall_s": 9.0, "error": "diverged"})  # a failed run says nothing
    taken = [first]
    while len(q):
        taken.append(q.take(threads=1))
    assert [s for t in taken for s in t] == specs  # every run once, in order
    # every run at 0.1 s per simulated s (the pair's mean, or the slowest pair's for a pair with none
    # yet): 2 s runs 5 in 1.1 s, 4 s runs ("long") 2; a task runs on into the next pair's runs
    cost = {"vehicle_realistic": 0.2, "long": 0.4}
    assert [len(t) for t in taken] == [1, 5, 5, 5, 5, 4, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 1]
    assert all(sum(cost[s.scenario] for s in t) <= 1.1 + 1e-9 for t in taken)
    mixed = [t for t in taken if len({(s.scenario, s.controller) for s in t}) > 1]
    assert [[(s.scenario, s.controller) for s in t] for t in mixed] == [
        [("vehicle_realistic", "pid")] + [("vehicle_realistic", "dsc")] * 4,
        [("vehicle_realistic", "dsc")] * 3 + [("long", "pid")],
        [("long", "pid"), ("long", "dsc")]]
    q.learn(specs[0], {"wall_s": 0.6, "error": ""})  # the pair's mean: 1 s for 6 simulated s
    q.pending = specs[:12][::-1]
    assert len(q.take(threads=1)) == 3
    # the end of the queue: at most remaining / (2 x threads) per task
    q = cp.Chunker(specs[:12], chunk_s=100.0)
    q.learn(specs[0], {"wall_s": 0.1, "error": ""})
    sizes = []
    while len(q):
        sizes.append(len(q.take(threads=2)))
    assert sizes == [3, 3, 2, 1, 1, 1, 1]


def test_chunked_tasks_give_the_same_rows_as_one_run_per_task(tmp_path: Path) -> None:
    specs = specs_of(tmp_path, 5)
    singles = InlineEngine()
    one = campaign(specs, tmp_path / "one.csv", singles, chunk_s=0.0)
    assert all(n == 1 for n, _ in singles.tasks)
    chunked = InlineEngine()
    many = campaign(specs, tmp_path / "many.csv", chunked, chunk_s=100.0)
    assert max(n for n, _ in chunked.tasks) > 1 and len(chunked.tasks) < len(specs)
    assert {k: without_times(r) for k, r in many.items()} == {k: without_times(r) for k, r in one.items()}
    assert all(r["error"] == "" and float(r["wall_s"]) > 0 and float(r["pos_rmse"]) > 0 for r in many.values())


def test_a_run_that_fails_its_task_fails_alone(tmp_path: Path) -> None:
    specs = specs_of(tmp_path, 5)
    ok = campaign(specs, tmp_path / "ok.csv", InlineEngine(), chunk_s=0.0)
    plain = InlineEngine()
    campaign(specs, tmp_path / "plain.csv", plain, chunk_s=100.0)
    cfg = next(c for c in plain.configs if len(c) > 1)[1]  # the second run of the first task of several
    crash = next(s for s in specs if s.cfg is cfg)
    engine = InlineEngine(crash=crash.cfg)
    rows = campaign(specs, tmp_path / "crash.csv", engine, chunk_s=100.0)
    failed = [n for n, f in engine.tasks if f]
    assert failed[0] > 1 and failed[1:] == [1]  # its task, then the run alone
    assert rows[crash.run_id]["error"] == "KilledWorker: lost" and rows[crash.run_id]["pos_rmse"] == ""
    for rid, r in rows.items():
        if rid != crash.run_id:
            assert without_times(r) == without_times(ok[rid])


@pytest.mark.parametrize("threads", [1, 3])
def test_the_engine_is_kept_two_tasks_per_thread_deep(tmp_path: Path, threads: int) -> None:
    specs = specs_of(tmp_path, 3)
    engine = InlineEngine(threads=threads)
    in_flight = []

    class Watch(Completed):
        def add(self, fut: Done) -> None:
            super().add(fut)
            in_flight.append(len(self.queue))

    engine.as_completed = Watch  # type: ignore[method-assign]
    campaign(specs, tmp_path / "runs.csv", engine, chunk_s=0.0)
    assert max(in_flight) == 2 * threads
