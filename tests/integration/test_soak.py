"""Soak (issue 7): a lockstep SITL run with noise and disturbances, checked for slow failures.

CI version (``test_soak_short``): ``AUVFTC_SOAK_S`` simulated seconds (default 300, about
30 s wall: lockstep runs ~10x real time), rotation every 100 s of log time. The 2-hour version
(``test_soak_two_hours``, 7200 simulated seconds, rotation every 10 min) runs only with
``--run-slow`` or ``AUVFTC_SOAK_LONG=1``.

Checks:
- memory flat: the service's RSS sampled after warm-up and at the end differ by less than
  ``max(8 MB, 10 %)``;
- NN weights bounded: ``/nn`` ``theta_norm`` finite, and its maximum over the last quarter of
  the run is no more than 1.5x the maximum over the second quarter (no growth trend);
- loop timing does not drift: every tick recorded exactly once (``/loop`` tick index
  contiguous across rotated files), median compute time in the last quarter at most 2x the
  first quarter's (+50 us);
- rotation: more than one file, every file finished and valid (``log check``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from auvftc import procs
from auvftc.tools import faults as F
from auvftc.tools import logread, logrepair

RATE_HZ = 50


def _run_soak(tmp_path: Path, sim_s: float, rotate_s: float) -> dict:
    over = {
        "controller": {"rate_hz": RATE_HZ},
        "sim": {"mode": "lockstep", "lockstep_step_s": 1.0 / RATE_HZ},
        "recorder": {"rotate_s": rotate_s, "keep_files": 0},
        "link": {"heartbeat_timeout_s": 5.0},
    }
    cfg = F.write_yaml(tmp_path / "soak.yaml", F.BASE, F.BASE_OVERRIDES, over)
    plant = procs.Plant(cfg, mode="lockstep")
    svc = procs.ServiceProc(cfg, plant.port, tmp_path / "logs", "--lockstep", "--duration", f"{sim_s:g}")
    rss: list[tuple[float, int]] = []
    try:
        svc.wait_tracking()
        t0 = time.monotonic()
        while svc.proc.poll() is None:
            kb = svc.rss_kb()
            if kb is not None:
                rss.append((time.monotonic() - t0, kb))
            time.sleep(0.5)
        rc, stats = svc.wait(30)
    finally:
        svc.kill()
        plant.stop()
    assert rc == 0 and stats is not None, svc.err.text()[-2000:]
    return {"stats": stats, "rss": rss, "files": svc.logs(), "wall_s": time.monotonic() - t0}


def _check(res: dict, sim_s: float) -> dict:
    stats, rss, files = res["stats"], res["rss"], res["files"]
    # rotation: several files, each finished and valid
    assert len(files) >= 2, files
    for f in files:
        chk = logrepair.check(f)
        assert chk["ok"], chk
    nn, loop = [], []
    for f in files:
        s = logread.scan(f, topics={"/nn", "/loop"})
        nn += [p["theta_norm"] for _, p in s.payloads("/nn")]
        loop += [p for _, p in s.payloads("/loop")]
    ticks = [p["tick"] for p in loop]
    assert ticks == list(range(len(ticks))) and len(ticks) == stats["ticks"], "a tick lost or duplicated"
    assert stats["ticks"] >= round(sim_s * RATE_HZ) - 2
    assert stats["recorder"]["dropped"] == 0 and stats["recorder"]["error"] is None
    # NN weights bounded
    th = np.array(nn, dtype=float)
    assert np.all(np.isfinite(th)), "non-finite NN weight norm"
    q = len(th) // 4
    assert th[3 * q:].max() <= 1.5 * th[q:2 * q].max() + 1e-6, (th[q:2 * q].max(), th[3 * q:].max())
    # loop timing: no drift
    cu = np.array([p["compute_us"] for p in loop])
    first, last = np.median(cu[:q]), np.median(cu[3 * q:])
    assert last <= 2.0 * first + 50.0, (first, last)
    assert stats["failsafe_state"] == "tracking"
    # memory flat after warm-up (first quarter of the samples)
    kb = np.array([k for _, k in rss])
    assert len(kb) >= 4, rss
    warm, end = kb[len(kb) // 4], kb[-1]
    assert end - warm < max(8192, 0.10 * warm), (warm, end)
    out = {"sim_s": sim_s, "wall_s": round(res["wall_s"], 1), "files": len(files), "ticks": stats["ticks"],
           "rss_kb_warm": int(warm), "rss_kb_end": int(end), "theta_norm_max": float(th.max()),
           "theta_norm_q2_max": float(th[q:2 * q].max()), "theta_norm_q4_max": float(th[3 * q:].max()),
           "compute_us_median_q1": float(first), "compute_us_median_q4": float(last)}
    print(out)
    return out


def test_soak_short(tmp_path: Path) -> None:
    sim_s = float(os.environ.get("AUVFTC_SOAK_S", "300"))
    _check(_run_soak(tmp_path, sim_s, rotate_s=sim_s / 3), sim_s)


def _slow_enabled(config: pytest.Config) -> bool:
    try:
        opt = bool(config.getoption("--run-slow"))
    except ValueError:  # the option is not registered
        opt = False
    return opt or os.environ.get("AUVFTC_SOAK_LONG") == "1"


@pytest.mark.slow
def test_soak_two_hours(tmp_path: Path, request: pytest.FixtureRequest) -> None:
    if not _slow_enabled(request.config):
        pytest.skip("2-hour soak: run with --run-slow or AUVFTC_SOAK_LONG=1")
    _check(_run_soak(tmp_path, 7200.0, rotate_s=600.0), 7200.0)
