"""Metrics: known answers, and log -> metrics equal to arrays -> metrics."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import example_tick

from auvftc.schema import RecorderConfig
from auvftc.service.io import topics
from auvftc.service.io.recorder import Recorder
from auvftc.tools import metrics
from auvftc.tools.logs import logread, runseries
from auvftc.tools.metrics import compute_metrics

RATE = 50.0


def _grid(duration: float = 40.0) -> np.ndarray:
    return np.arange(round(duration * RATE)) / RATE


def test_known_answers() -> None:
    t = _grid(40.0)  # 2000 ticks, whole periods of a 1 Hz sine
    a = 0.3
    ex = a * np.sin(2 * np.pi * t)  # mean square over whole periods: a^2 / 2
    ey = np.where(t < 20.0, 1.0, 0.1)  # a transient then a constant
    epsi = np.full_like(t, 2 * np.pi + 0.05)  # wrapped to 0.05
    tau = np.column_stack([np.full_like(t, 3.0), np.full_like(t, -4.0), 2 * np.sin(2 * np.pi * t)])
    m = compute_metrics(t, np.column_stack([ex, ey, epsi]), tau)
    assert m["ticks"] == 2000 and m["duration_s"] == pytest.approx(39.98)
    assert m["mse"]["x"] == pytest.approx(a**2 / 2, rel=1e-12)
    assert m["mse"]["y"] == pytest.approx((1000 * 1.0 + 1000 * 0.01) / 2000)
    assert m["mse"]["psi"] == pytest.approx(0.05**2)
    assert m["rmse"]["x"] == pytest.approx(a / math.sqrt(2), rel=1e-12)
    assert m["mse_steady"]["y"] == pytest.approx(0.01)
    assert m["rmse_steady"]["y"] == pytest.approx(0.1)
    assert m["mse_steady"]["x"] == pytest.approx(a**2 / 2, rel=1e-12)
    assert m["max_abs_steady"]["y"] == pytest.approx(0.1)
    assert m["max_abs_steady"]["psi"] == pytest.approx(0.05)
    assert m["tau_rms"] == pytest.approx({"x": 3.0, "y": 4.0, "n": math.sqrt(2)})
    assert m["tau_peak"]["y"] == 4.0 and m["tau_peak"]["n"] == pytest.approx(2 * math.sin(2 * math.pi * 12 / 50))
    assert m["observer_rmse"] is None and m["loop"] is None and m["saturation_fraction"] is None
    assert m["failsafe_events"] == {"count": 0, "events": []}


def test_steady_window_is_measured_from_the_first_tick() -> None:
    t = 1000.0 + _grid(30.0)
    e = np.column_stack([np.where(t - 1000.0 < 20.0, 5.0, 0.0), np.zeros_like(t), np.zeros_like(t)])
    m = compute_metrics(t, e, np.zeros((len(t), 3)), steady_from_s=20.0)
    assert m["mse_steady"]["x"] == 0.0 and m["mse"]["x"] == pytest.approx(25 * 2 / 3)


def test_observer_loop_saturation_extras() -> None:
    t = _grid(10.0)
    n = len(t)
    nu_true = np.zeros((n, 3))
    nu_hat = nu_true + [0.1, -0.2, 0.3]
    nu_true[:10] = np.nan  # no truth there: skipped
    lateness = np.arange(n) / (n - 1)  # uniform 0..1 ms
    m = compute_metrics(t, np.zeros((n, 3)), np.zeros((n, 3)), nu_hat, nu_true, observer_from_s=0.0,
                        saturated=np.arange(n) < n // 4, lateness_ms=lateness,
                        compute_us=np.full(n, 700.0), missed=np.r_[np.zeros(n - 2), 1, 2],
                        failsafe_events=[{"t_s": 1.0, "from": "ok", "to": "hold", "reason": "x"}])
    assert m["observer_rmse"] == pytest.approx({"u": 0.1, "v": 0.2, "r": 0.3})
    assert m["saturation_fraction"] == pytest.approx(0.25)
    assert m["loop"]["lateness_ms"] == pytest.approx({"p50": 0.5, "p99": 0.99, "max": 1.0})
    assert m["loop"]["compute_us"] == {"p50": 700.0, "p99": 700.0}
    assert m["loop"]["missed_deadlines"] == 3
    assert m["failsafe_events"]["count"] == 1
    # the observer is scored only after its start-up transient (observer_from_s)
    late = t >= 5.0
    nu_hat[~late] += 10.0
    m5 = compute_metrics(t, np.zeros((n, 3)), np.zeros((n, 3)), nu_hat, nu_true, observer_from_s=5.0)
    assert m5["observer_rmse"] == pytest.approx({"u": 0.1, "v": 0.2, "r": 0.3})
    assert compute_metrics(t, np.zeros((n, 3)), np.zeros((n, 3)),
                           steady_from_s=100.0)["mse_steady"]["x"] is None


def test_bad_shapes_rejected() -> None:
    with pytest.raises(ValueError):
        compute_metrics(np.array([]), np.zeros((0, 3)), np.zeros((0, 3)))


def _random_run(path: Path, n: int = 1500, truth_every: int = 1) -> dict:
    """Record a run with random errors; return the arrays it was made of."""
    rng = np.random.default_rng(7)
    t = 3.0 + _grid(n / RATE)
    e = rng.normal(0, [0.05, 0.08, 0.02], (n, 3))
    tau = rng.normal(0, [10, 10, 2], (n, 3))
    nu_hat = rng.normal(0, 0.3, (n, 3))
    nu_true = nu_hat + rng.normal(0, 0.01, (n, 3))
    sat = rng.random(n) < 0.1
    with Recorder(RecorderConfig(), path=path, synchronous=True) as rec:
        for i in range(n):
            t_ns = 7_000_000_000 + i * 20_000_000
            tick = example_tick(t[i])
            tick.e, tick.tau, tick.nu_hat, tick.saturated = e[i], tau[i], nu_hat[i], bool(sat[i])
            tick.e_true = e[i]  # as `auvftc simulate` records it: the score uses the true error
            rec.write_tick(tick, t_ns)
            rec.write("/loop", t_ns, topics.loop_message(i, t_ns, i % 7 * 0.1, 800 + i % 5, 0))
            if i % truth_every == 0:  # truth arrives 3 ms after the tick
                rec.write("/truth", t_ns + 3_000_000, topics.truth_message(t[i], e[i], nu_true[i]))
    return {"t": t, "e": e, "tau": tau, "nu_hat": nu_hat, "nu_true": nu_true, "sat": sat}


def test_summary_of_a_log_equals_compute_metrics_of_its_arrays(tmp_path: Path) -> None:
    a = _random_run(tmp_path / "r.mcap")
    n = len(a["t"])
    got = metrics.summarize(logread.scan(tmp_path / "r.mcap"), steady_from_s=10.0)
    want = compute_metrics(a["t"], a["e"], a["tau"], a["nu_hat"], a["nu_true"], 10.0,
                           saturated=a["sat"], lateness_ms=np.arange(n) % 7 * 0.1,
                           compute_us=800.0 + np.arange(n) % 5, missed=np.zeros(n), error_source="true")
    assert got == {**want, "tau_limits": None}  # the log has no config: no saturation to show


def test_truth_farther_than_the_match_window_is_not_used(tmp_path: Path) -> None:
    a = _random_run(tmp_path / "r.mcap", n=500, truth_every=25)  # truth at 2 Hz
    rs = runseries.run_series(logread.scan(tmp_path / "r.mcap"))
    have = np.isfinite(rs.nu_true[:, 0])
    assert 0 < have.sum() < len(have)  # only ticks within 0.1 s of a truth sample
    i = np.flatnonzero(have)
    nearest = (i + 12) // 25 * 25
    assert np.allclose(rs.nu_true[i], a["nu_true"][np.minimum(nearest, 475)])


def test_unfinished_file_reads_up_to_the_last_complete_chunk(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recorder(RecorderConfig(), path=path, synchronous=True) as rec:
        for i in range(300):
            rec.write_tick(example_tick(i * 0.02), i * 20_000_000)
            if i in (99, 199):
                rec.flush()  # chunks end after ticks 99 and 199 (and at finish)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    ends = []
    for n in range(200, 300):  # the third chunk holds ticks 200..299
        cut.write_bytes(data[: len(data) * n // 300])
        ends.append(logread.scan(cut).count("/tracking_error"))
    assert set(ends) <= {100, 200, 300} and 200 in ends
    s = logread.scan(cut)
    assert not s.finished and s.truncated
    assert logread.scan(path).finished


def test_not_an_mcap_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_text("hello")
    with pytest.raises(logread.LogError, match="not an MCAP"):
        logread.scan(bad)
    with pytest.raises(logread.LogError, match="cannot open"):
        logread.scan(tmp_path / "missing.mcap")


def test_fake_tick_object_is_accepted() -> None:
    z = np.zeros(3)
    tick = SimpleNamespace(t=0.0, eta=z, eta_d=z, eta_d_dot=z, e=z, eta_hat=z, nu_hat=z,
                           alpha1=z, x2c=z, x2c_dot=z, xi1=z, xi2=z, z1=z, z2=z, tau_cmd=z,
                           tau=z, saturated=np.bool_(True), theta_norm=np.float64(2.0),
                           hold=False, controller="pid")
    msgs = dict(topics.tick_messages(tick))
    assert msgs["/tau"]["saturated"] is True and msgs["/nn"]["theta_norm"] == 2.0
