"""`auvftc chaos`: a seeded lockstep soak with a random sensor or link fault every minute.

``auvftc chaos [--duration S] [--every S] [--seed N] [--config F] [--json] [--out FILE.md]``

The plant (``auvftc sim --mode lockstep``) and the service (``auvftc run --lockstep``) run for
``--duration`` simulated seconds (default 7200: two hours, about 10 min of wall time on an idle
2-core machine). After a fault-free warm-up (``WARMUP_S``) a fault drawn from the whole
catalogue starts every ``--every`` seconds, scheduled in ``sensors.faults`` on the plant's clock:
the fault matrix's sensor cases (position / yaw jumps of random direction and size, NaN bursts,
one-stream and whole-pose dropouts with the heartbeat on, frozen positions, time_boot_ms steps,
reordered fixes, latency steps) and the link's (:data:`LINK_FAULTS`, stream ``link``: loss bursts
both ways, delay steps, freezes of the whole vehicle). The log rotates every 10 minutes of log
time.

Judged, and reported with the figures:

- no crash: the service exits 0 at the end and reports ``tracking``; every tick logged once
  across the rotated files, each file finished and valid (``log check``); nothing dropped;
- memory flat: the service's RSS after warm-up and at the end differ by < max(8 MB, 10 %);
- NN weights bounded (``theta_norm`` finite, the last quarter's maximum <= 2x the first half's:
  a fault makes the network learn, so the figure is a growth trend, not a constant);
- loop timing flat: the median compute time of the last quarter <= 2x the first's + 50 us;
- recovery: after each fault, the time until the *true* position and heading errors (the
  plant's truth moved into the service's frame by its ``/origin``, against the mission's
  reference less the relocations' shift, ``/relocation``) are back in the band and stay there
  5 s. The band is 3x the 95th percentile of the warm-up's errors (at least 0.3 m and 10 deg).
  Pass: every fault recovers within ``RECOVER_S`` = 30 s. Reported overall and per kind.

The link's wall-time datagram impairments (``sim.impair_in/out``: jitter, duplication, random
reordering) are not scheduled here: lockstep waits for every setpoint, so they would slow the
run, not the vehicle's clock; ``auvftc faults`` runs them in realtime.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from auvftc import procs
from auvftc.tools.logs import logread, logrepair, runseries
from auvftc.tools.robustness import cases

RATE_HZ = 50.0
WARMUP_S = 120.0  # no fault before this; [WARMUP_S / 2, WARMUP_S) sets the band
RECOVER_S = 30.0
STAY_S = 5.0  # back in band means: stays in band this long
ROTATE_S = 600.0


# The link's faults (``sensors.faults`` stream link, scheduled on the plant's clock: lockstep repeats
# them exactly), each drawn with random parameters in :func:`draw_faults`: a loss burst both ways, a
# delay step of everything the vehicle sends, a freeze (the vehicle silent and deaf).
LINK_FAULTS: tuple[dict[str, Any], ...] = (
    {"kind": "loss", "stream": "link", "start_s": 0, "duration_s": 10, "loss": 0.5},
    {"kind": "latency", "stream": "link", "start_s": 0, "duration_s": 10, "latency_s": 0.2},
    {"kind": "dropout", "stream": "link", "start_s": 0, "duration_s": 2},
)


def fault_kind(f: dict[str, Any]) -> str:
    """A fault's kind in the report: ``kind/stream`` (``dropout/link`` is a freeze)."""
    return f"{f['kind']}/{f['stream']}"


def draw_faults(rng: np.random.Generator, duration_s: float, every_s: float) -> list[dict[str, Any]]:
    """One fault per ``every_s`` from WARMUP_S on (each ends >= RECOVER_S before the next), drawn
    from the whole catalogue: the fault matrix's sensor cases and :data:`LINK_FAULTS`."""
    catalogue = [f for case in cases.SENSOR_CASES for f in case.sensor] + list(LINK_FAULTS)
    out = []
    t = WARMUP_S
    while t + every_s <= duration_s + 1e-9:
        f = dict(catalogue[rng.integers(len(catalogue))])
        if f["kind"] == "jump" and "north_m" in f:
            size, bearing = rng.uniform(2.0, 10.0), rng.uniform(0.0, 2 * math.pi)
            f.update(north_m=round(size * math.cos(bearing), 3), east_m=round(size * math.sin(bearing), 3))
        elif f["kind"] == "jump":
            f["yaw_deg"] = round(float(rng.choice([-1, 1]) * rng.uniform(10.0, 60.0)), 2)
        elif f["stream"] == "link":  # a burst of 20-90 % loss for 2-15 s, a 0.05-0.5 s delay step for
            # 5-20 s, a freeze of 0.5-10 s
            lo, hi = {"loss": (2.0, 15.0), "latency": (5.0, 20.0), "dropout": (0.5, 10.0)}[f["kind"]]
            f["duration_s"] = round(float(rng.uniform(lo, hi)), 2)
            if f["kind"] == "loss":
                f["loss"] = round(float(rng.uniform(0.2, 0.9)), 2)
            elif f["kind"] == "latency":
                f["latency_s"] = round(float(rng.uniform(0.05, 0.5)), 3)
        f["duration_s"] = min(float(f["duration_s"]), every_s - RECOVER_S)
        f["start_s"] = round(t + rng.uniform(0.0, 5.0), 3)
        out.append(f)
        t += every_s
    return out


def run(config: str | Path, duration_s: float, every_s: float, seed: int, workdir: Path) -> dict[str, Any]:
    """Plant + service in lockstep with the drawn faults; the service's stats, RSS samples, logs."""
    faults = draw_faults(np.random.default_rng(seed), duration_s, every_s)
    over = {
        "controller": {"rate_hz": RATE_HZ},
        "sim": {"mode": "lockstep", "lockstep_step_s": 1.0 / RATE_HZ},
        "recorder": {"rotate_s": min(ROTATE_S, duration_s / 3), "keep_files": 0},
        "link": {"heartbeat_timeout_s": 5.0},
        "sensors": {"faults": faults, "seed": seed},
    }
    cfg = cases.write_yaml(workdir / "chaos.yaml", config, cases.BASE_OVERRIDES, over)
    plant = procs.Plant(cfg, mode="lockstep")
    svc = procs.ServiceProc(cfg, plant.port, workdir / "logs", "--lockstep", "--duration", f"{duration_s:g}")
    rss: list[int] = []
    t0 = time.monotonic()
    try:
        svc.wait_tracking()
        while svc.proc.poll() is None:
            kb = svc.rss_kb()
            if kb is not None:
                rss.append(kb)
            time.sleep(0.5)
        rc, stats = svc.wait(30)
    finally:
        svc.kill()
        plant.stop()
    return {"rc": rc, "stats": stats, "rss": rss, "files": svc.logs(), "faults": faults,
            "wall_s": time.monotonic() - t0, "stderr": svc.stderr_text()[-3000:]}


def _band(values: np.ndarray, floor: float) -> float:
    return max(floor, 3.0 * float(np.percentile(values, 95))) if len(values) else floor


def _distribution(rec: list[float | None]) -> dict[str, Any] | None:
    """Recovery times [s]: how many faults, the median, p95 and max of those that recovered
    (rounded to 10 ms, the tick's half), and how many did not (within 60 s)."""
    if not rec:
        return None
    done = np.array([r for r in rec if r is not None], dtype=float)
    out: dict[str, Any] = {"n": len(rec), "median": None, "p95": None, "max": None,
                           "not_recovered": len(rec) - len(done)}
    if len(done):
        out.update(median=round(float(np.median(done)), 2), p95=round(float(np.percentile(done, 95)), 2),
                   max=round(float(done.max()), 2))
    return out


def judge(res: dict[str, Any], duration_s: float) -> dict[str, Any]:
    """The figures and the verdict of one chaos run (module docstring)."""
    stats, files = res["stats"] or {}, res["files"]
    checks: dict[str, bool] = {"exit_0": res["rc"] == 0 and bool(stats),
                               "tracking_at_end": stats.get("failsafe_state") == "tracking"}
    valid = [logrepair.check(f)["ok"] for f in files]
    checks["files_valid"] = bool(files) and all(valid)
    t, d, psi, nn, ticks, compute = [], [], [], [], [], []
    offset = (0.0, 0.0)  # the relocations' reference offset, carried across rotated files
    for f in files:
        s = logread.scan(f, topics={*runseries.RUN_TOPICS, "/nn"})
        loop = [p for _, p in s.payloads("/loop")]
        ticks += [p["tick"] for p in loop]
        compute += [p["compute_us"] for p in loop]
        nn += [p["theta_norm"] for _, p in s.payloads("/nn")]
        try:
            rs = runseries.run_series(s, offset)
        except logread.LogError:  # a file with no tick in it (rotated at the very end)
            continue
        if rs.ref_offset is not None and len(rs.ref_offset):
            offset = tuple(rs.ref_offset[-1])
        if rs.e_true is None:
            continue
        t.append(rs.t)
        d.append(np.hypot(rs.e_true[:, 0], rs.e_true[:, 1]))
        psi.append(np.degrees(np.abs(rs.e_true[:, 2])))
    checks["ticks_contiguous"] = ticks == list(range(len(ticks))) and len(ticks) == stats.get("ticks")
    checks["nothing_dropped"] = (stats.get("recorder") or {}).get("dropped") == 0
    th = np.array(nn, dtype=float)
    q = len(th) // 4
    checks["nn_bounded"] = bool(len(th)) and bool(np.all(np.isfinite(th))) and \
        th[3 * q:].max() <= 2.0 * th[:2 * q].max() + 1e-6
    cu = np.array(compute, dtype=float)
    qc = len(cu) // 4
    checks["compute_flat"] = qc > 0 and np.median(cu[3 * qc:]) <= 2.0 * np.median(cu[:qc]) + 50.0
    kb = np.array(res["rss"])
    warm, end = (int(kb[len(kb) // 4]), int(kb[-1])) if len(kb) >= 4 else (None, None)
    checks["memory_flat"] = warm is not None and end - warm < max(8192, 0.10 * warm)
    out: dict[str, Any] = {"sim_s": duration_s, "wall_s": round(res["wall_s"], 1), "files": len(files),
                           "ticks": stats.get("ticks"), "rss_kb_warm": warm, "rss_kb_end": end,
                           "theta_norm_max": float(th.max()) if len(th) else None,
                           "compute_us_median_q1": float(np.median(cu[:qc])) if qc else None,
                           "compute_us_median_q4": float(np.median(cu[3 * qc:])) if qc else None}
    rows = []
    if t:
        t_all, d_all, p_all = np.concatenate(t), np.concatenate(d), np.concatenate(psi)
        warm_sel = (t_all >= WARMUP_S / 2) & (t_all < WARMUP_S)
        band_m, band_deg = _band(d_all[warm_sel], 0.3), _band(p_all[warm_sel], 10.0)
        out.update(band_m=round(band_m, 3), band_deg=round(band_deg, 2))
        ok = (d_all <= band_m) & (p_all <= band_deg)
        stay = round(STAY_S * RATE_HZ)
        for f in res["faults"]:
            t_end = f["start_s"] + f["duration_s"]
            during = (t_all >= f["start_s"]) & (t_all < t_end + RECOVER_S)
            after = np.flatnonzero(t_all >= t_end)
            rec = None
            for i in after:
                if t_all[i] > t_end + 60.0:
                    break
                if ok[i:i + stay].all() and len(ok[i:i + stay]) == stay:
                    rec = round(float(t_all[i] - t_end), 2)
                    break
            rows.append({**{k: f[k] for k in f if k != "start_s"}, "start_s": f["start_s"],
                         "max_error_m": round(float(d_all[during].max()), 3) if during.any() else None,
                         "max_error_deg": round(float(p_all[during].max()), 2) if during.any() else None,
                         "recovery_s": rec})
    rec = [r["recovery_s"] for r in rows]
    checks["recovered_within_30s"] = bool(rows) and all(r is not None and r <= RECOVER_S for r in rec)
    out["recovery_s"] = _distribution(rec)
    out["recovery_by_kind"] = {k: _distribution([r["recovery_s"] for r in rows if fault_kind(r) == k])
                               for k in sorted({fault_kind(r) for r in rows})}
    out["faults"] = rows
    out["not_recovered"] = sum(r is None or r > RECOVER_S for r in rec)
    out["checks"] = {k: bool(v) for k, v in checks.items()}
    out["pass"] = all(out["checks"].values())
    return out


def markdown(res: dict[str, Any], command: str, load: tuple[str, str]) -> str:
    """docs/chaos.md: the command, the checks, the recovery distribution, every fault."""
    lines = ["# Chaos soak", "", "<!-- Generated by the command below; do not edit by hand. -->", "",
             f"```sh\n{command}\n```", "",
             f"{res['sim_s']:g} simulated seconds in lockstep ({res['wall_s']:g} s wall, load average "
             f"{load[0]} at the start and {load[1]} at the end: `cat /proc/loadavg`), {len(res['faults'])} "
             f"faults, {res['files']} log files, {res['ticks']} ticks. Verdict: "
             f"**{'pass' if res['pass'] else 'FAIL'}**.", "", "| check | result |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else 'NO'} |" for k, v in res["checks"].items()]
    r = res.get("recovery_s") or {}
    lines += ["", f"Band: true position error <= {res.get('band_m')} m and heading <= {res.get('band_deg')} deg "
              f"(3x the warm-up's 95th percentile, floors 0.3 m / 10 deg), held {STAY_S:g} s. Recovery after the "
              f"fault ends: median {r.get('median')} s, p95 {r.get('p95')} s, max {r.get('max')} s; "
              f"{res['not_recovered']} not back within {RECOVER_S:g} s. Service RSS {res['rss_kb_warm']} kB after "
              f"warm-up, {res['rss_kb_end']} kB at the end.", "",
              "Recovery per kind of fault:", "", "| kind / stream | faults | median [s] | p95 [s] | max [s] "
              "| not back within 60 s |", "|---|---|---|---|---|---|"]
    for k, d in (res.get("recovery_by_kind") or {}).items():
        lines.append(f"| {k} | {d['n']} | {d['median']} | {d['p95']} | {d['max']} | {d['not_recovered']} |")
    lines += ["",
              "| start [s] | kind | stream | parameters | duration [s] | max error [m] | max heading error [deg] "
              "| recovery [s] |", "|---|---|---|---|---|---|---|---|"]
    for f in res["faults"]:
        params = ", ".join(f"{k} {v}" for k, v in f.items() if k not in
                           ("kind", "stream", "start_s", "duration_s", "max_error_m", "max_error_deg", "recovery_s"))
        lines.append(f"| {f['start_s']:g} | {f['kind']} | {f['stream']} | {params or '-'} | {f['duration_s']:g} | "
                     f"{f['max_error_m']} | {f['max_error_deg']} | {f['recovery_s']} |")
    return "\n".join(lines) + "\n"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=7200.0, metavar="S", help="simulated seconds (default 7200)")
    p.add_argument("--every", type=float, default=60.0, metavar="S", help="one fault every S seconds (default 60)")
    p.add_argument("--seed", type=int, default=1, help="draws the faults and the plant's noise (default 1)")
    p.add_argument("--out", metavar="FILE.md", help="also write the report as Markdown (docs/chaos.md)")


def main(args: argparse.Namespace) -> int:
    from auvftc.errors import CommandError

    if not args.duration >= WARMUP_S + args.every or not args.every > RECOVER_S:
        raise CommandError(f"--duration must be >= {WARMUP_S:g} + --every, and --every > {RECOVER_S:g} s")
    config = args.config or cases.BASE
    load0 = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    with tempfile.TemporaryDirectory(prefix="auvftc-chaos-") as tmp:
        res = judge(run(config, args.duration, args.every, args.seed, Path(tmp)), args.duration)
    load1 = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    if args.out:
        cmd = (f"auvftc chaos --duration {args.duration:g} --every {args.every:g} --seed {args.seed}"
               + (f" --config {args.config}" if args.config else "") + f" --out {args.out}")
        Path(args.out).write_text(markdown(res, cmd, (load0, load1)))
    if args.json:
        print(json.dumps(res), flush=True)
    else:
        r = res.get("recovery_s") or {}
        print(f"auvftc chaos: {'pass' if res['pass'] else 'FAIL'}; {len(res['faults'])} faults, recovery median "
              f"{r.get('median')} s, max {r.get('max')} s; {res['not_recovered']} not recovered; "
              f"failed checks: {[k for k, v in res['checks'].items() if not v] or 'none'}", file=sys.stdout)
    return 0 if res["pass"] else 1
