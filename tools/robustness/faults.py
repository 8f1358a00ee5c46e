"""Fault matrix: the service against the SITL plant under link impairments and faults.

``auvftc faults [--quick] [--case NAME ...] [--config F] [--json] [--out docs/robustness.md]``

Every case is a real ``auvftc sitl``-style mission: ``auvftc sim`` (the plant) and
``auvftc run`` (the service) as two processes over UDP on 127.0.0.1, the plant's
``sim.impair_in`` (service -> plant) / ``sim.impair_out`` (plant -> service) impairments set
from the case, and faults injected from outside on the wall clock (``SIGSTOP``/``SIGCONT`` of the
plant = pose and heartbeat dropout, plant killed and restarted on the same port = vehicle
reboot), or scheduled in the plant's sensor streams (``sensors.faults``: a position or yaw jump,
NaN fields, a dropout of one stream while the heartbeat goes on, frozen values, a time_boot_ms
step, reordered fixes, a latency step; ``cases.SENSOR_CASES``). Each case runs in three phases: ``pre`` (nominal),
``fault``, ``post`` (fault cleared). From the service's MCAP log it records: did the service crash
(exit code, and the log must be readable), did it go neutral (a failsafe transition to ``hold``/``stopped``) and
when it should have, did it recover (back to ``tracking``), the steady tracking error after
recovery compared with the pre-fault band, and the failsafe events with their reasons.

Hostile traffic (signing, floods, a second pilot, fuzzed input) is the test suite's: docs/security.md.

The plant and service children are ``auvftc.procs.Plant`` / ``ServiceProc`` (shared with the
tests); :func:`run_case` and ``cases.write_yaml`` are also used by the fault, crash-safety, soak and
security tests.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from auvftc import config as config_mod
from auvftc.procs import Plant, ServiceProc
from auvftc.service.codes import Code
from auvftc.tools.metrics import rms
from auvftc.tools.robustness.cases import (
    BASE,
    BASE_OVERRIDES,
    CASES,
    FULL_TIMING,
    QUICK,
    QUICK_TIMING,
    SENSOR_FAULT_AT_S,
    Case,
    Timing,
    sensor_schedule,
    write_yaml,
)


def true_excursion(log: Path, t_fault0_ns: int, t_end_ns: int, window_s: float) -> dict[str, float | None]:
    """Largest true position [m] / heading [deg] error from the fault start to t_end, minus the
    largest of the window_s before the fault (the service's clock): the log's /truth (nearest
    within runseries.TRUTH_MATCH_S) - /reference per tick; None without truth in both spans."""
    from auvftc.service.core.frames import wrap
    from auvftc.tools.logs import logread, runseries

    s = logread.scan(log, topics={"/tracking_error", "/truth", "/reference", "/origin", "/relocation"})
    none = {"true_excursion_m": None, "true_excursion_deg": None}
    truth = runseries.truth_in_service(s)
    if truth is None:
        return none
    tick = logread.series(s, "/tracking_error")["log_time_ns"]
    eta = runseries.aligned(truth, "", runseries.NED, tick, runseries.TRUTH_MATCH_S * 1e9)
    eta_d = runseries.aligned(logread.series(s, "/reference"), "eta_d.", runseries.NED, tick)
    if eta is None or eta_d is None:
        return none
    eta_d[:, :2] -= runseries.reference_offset(s, tick)
    e = eta - eta_d
    t = tick - s.control_offset_ns()
    ok = np.isfinite(e).all(axis=1)
    pre = ok & (t >= t_fault0_ns - round(window_s * 1e9)) & (t < t_fault0_ns)
    after = ok & (t >= t_fault0_ns) & (t < t_end_ns)
    if not pre.any() or not after.any():
        return none
    d, psi = np.hypot(e[:, 0], e[:, 1]), np.degrees(np.abs(wrap(e[:, 2])))
    return {"true_excursion_m": round(float(d[after].max() - d[pre].max()), 3),
            "true_excursion_deg": round(float(psi[after].max() - psi[pre].max()), 2)}





def _gcs_rearm(port: int, timeout: float = 5.0) -> bool:
    """The operator re-arms the rebooted vehicle in MANUAL (a GCS on sysid 250)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=250, source_component=190)
    try:
        mav = conn.mav
        ok = {"mode": False, "arm": False}
        end = time.monotonic() + timeout
        while time.monotonic() < end and not all(ok.values()):
            mav.heartbeat_send(6, 8, 0, 0, 0)
            if not ok["mode"]:
                mav.command_long_send(1, 1, 176, 0, 1, 19, 0, 0, 0, 0, 0)
            if not ok["arm"]:
                mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            t_try = time.monotonic() + 0.5
            while time.monotonic() < t_try:
                m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
                if m is not None and m.result == 0:
                    ok["mode" if m.command == 176 else "arm"] = True
        return all(ok.values())
    finally:
        conn.close()


def analyze(log: Path, t_track_ns: int, t_fault0_ns: int | None, t_fault1_ns: int | None,
            t_end_ns: int, timing: Timing) -> dict[str, Any]:
    """Failsafe events and tracking-error bands from the service's log (times: its clock)."""
    from auvftc.tools.logs import logread

    s = logread.scan(log, topics={"/failsafe", "/tracking_error", "/loop", "/log"})
    off = s.control_offset_ns()  # log time = the service clock + this (Unix time)

    def payloads(topic: str) -> list[tuple[int, dict[str, Any]]]:
        return [(t - off, p) for t, p in s.payloads(topic)]

    events = [(t, p["from"], p["to"], p["reason"]) for t, p in payloads("/failsafe")]  # (reason: the codes)
    err = [(t, math.hypot(p["x"], p["y"]), p["psi"]) for t, p in payloads("/tracking_error")
           if p["x"] is not None and p["y"] is not None and p["psi"] is not None]
    ref = t_fault0_ns if t_fault0_ns is not None else t_track_ns
    w = round(timing.window_s * 1e9)

    def band(t0: int, t1: int) -> dict[str, float | None]:
        sel = [(d, psi) for t, d, psi in err if t0 <= t < t1]
        return {"pos_rms_m": rms([d for d, _ in sel]), "yaw_rms_rad": rms([p for _, p in sel]), "n": len(sel)}

    fault_end = t_fault1_ns if t_fault1_ns is not None else t_track_ns
    neutral = [e for e in events if e[2] in ("hold", "stopped") and e[0] >= t_track_ns]
    neutral_in_fault = [e for e in neutral if t_fault0_ns is not None and t_fault0_ns <= e[0] <= fault_end + 2e9]
    back = [e for e in events if e[2] == "tracking" and neutral and e[0] > neutral[0][0]]
    reboots = [t for t, p in payloads("/log") if p.get("code") == Code.VEHICLE_REBOOT]
    clock_steps = [t for t, p in payloads("/log") if p.get("code") == Code.CLOCK_STEP]  # (not the estimate's step)
    loop = payloads("/loop")
    late = np.array([p["lateness_ms"] for t, p in loop if t >= t_track_ns]) if loop else np.zeros(0)
    return {
        "events": [{"t_s": round((t - ref) / 1e9, 3), "from": a, "to": b, "reason": r} for t, a, b, r in events],
        "went_neutral": bool(neutral),
        "neutral_latency_s": None if not neutral_in_fault else round((neutral_in_fault[0][0] - ref) / 1e9, 3),
        "recovered": bool(back) and (not neutral or events[-1][2] == "tracking"),
        "recovery_s": None if not back else round(
            (back[-1][0] - (t_fault1_ns if t_fault1_ns is not None else neutral[-1][0])) / 1e9, 3),
        "pre": band(ref - w, ref) if t_fault0_ns is not None else None,
        "post": band(t_end_ns - w, t_end_ns),
        "reboot_detected_s": [round((t - ref) / 1e9, 3) for t in reboots],
        "clock_step_s": [round((t - ref) / 1e9, 3) for t in clock_steps],
        "lateness_p99_ms": float(np.percentile(late, 99)) if late.size else None,
        "lateness_max_ms": float(late.max()) if late.size else None,
        "missed": int(sum(p["missed"] for _, p in loop)),
        "log_finished": s.finished,
    }


def case_config(case: Case, workdir: Path, timing: Timing = QUICK_TIMING, base: str | Path = BASE,
                seed: int | None = None) -> Path:
    """``workdir``/config.yaml: the base config, the matrix's overrides, the case's impairments (both
    directions), overrides and sensor schedule, and ``seed`` as ``sim.seed`` (None: the config's)."""
    workdir.mkdir(parents=True, exist_ok=True)
    imp = dict(case.impair)
    return write_yaml(workdir / "config.yaml", base, BASE_OVERRIDES,
                      {"sim": {"impair_in": imp, "impair_out": imp}} if imp else {}, case.overrides,
                      sensor_schedule(case, timing) if case.sensor else {},
                      {"sim": {"seed": seed}} if seed is not None else {})


def run_case(case: Case, workdir: Path, timing: Timing = QUICK_TIMING, base: str | Path = BASE,
             seed: int | None = None) -> dict[str, Any]:
    """Run one case; returns its row (see :func:`analyze`) plus crash/exit information.
    ``seed``: the plant's ``sim.seed`` (its impairments' draws; None: the config's)."""
    cfg = case_config(case, workdir, timing, base, seed)
    plant = Plant(cfg, mode="realtime", port=0)
    t_plant0 = time.monotonic()  # the plant's clock starts (about) when it says it listens
    plants = [plant]
    svc: ServiceProc | None = None
    row: dict[str, Any] = {"case": case.name, "description": case.description}
    if seed is not None:
        row["seed"] = seed
    t_fault0 = t_fault1 = None
    try:
        svc = ServiceProc(cfg, plant.port, workdir / "logs")
        t = svc.err.wait_for("tracking at", 120.0)  # start-up retries commands under heavy loss
        if t is None:
            rc = svc.kill() if svc.proc.poll() is None else svc.proc.returncode
            last = [ln for ln in svc.stderr_text().splitlines() if ln.strip()][-1:] or ["?"]
            row.update({"crashed": rc not in (1, 2), "exit_code": rc, "startup_failed": last[0][:200]})
            return row
        t_track = t
        time.sleep(timing.pre_s)
        if case.action == "sensor":  # scheduled in the plant: wait for its window to pass
            t0 = t_plant0 + SENSOR_FAULT_AT_S + timing.pre_s
            time.sleep(max(0.0, t0 + case.fault_s - time.monotonic()))
            t_fault0, t_fault1 = round(t0 * 1e9), round((t0 + case.fault_s) * 1e9)
        elif case.action is not None:
            t_fault0 = time.monotonic_ns()
            if case.action == "freeze":
                plant.pause()
                time.sleep(case.fault_s)
                plant.resume()
            elif case.action.startswith("reboot"):
                plant.kill()
                time.sleep(case.fault_s)
                plant = Plant(cfg, mode="realtime", port=plant.port)
                plants.append(plant)
                if case.action == "reboot_rearm":
                    time.sleep(1.0)  # the operator notices
                    row["rearmed"] = _gcs_rearm(plant.port)
            t_fault1 = time.monotonic_ns()
        time.sleep(timing.post_s)
        t_end = time.monotonic_ns()
        alive = svc.proc.poll() is None
        rc, stats = svc.stop()
        row.update({"crashed": not alive or rc != 0 or stats is None, "exit_code": rc})
        logs = svc.logs()
        if logs:
            row.update(analyze(logs[-1], round(t_track * 1e9), t_fault0, t_fault1, t_end, timing))
            if case.sensor:
                row.update(true_excursion(logs[-1], t_fault0, t_end, timing.window_s))
        if stats:
            row["pose_rejects"] = stats["pose"]["rejects"]
            row["pose_out_of_order"] = stats["pose"].get("out_of_order")
            row["link_ignored"] = stats["link"]["ignored"]
            row["recorder_error"] = stats["recorder"]["error"]
        return row
    except Exception as exc:  # a harness failure is reported in the row, not raised
        row.update({"crashed": True, "error": f"{type(exc).__name__}: {exc}"[:300]})
        return row
    finally:
        if svc is not None:
            svc.kill()
        for p in plants:
            p.kill()


def judge(row: dict[str, Any], case: Case, nominal_pos_rms: float | None) -> dict[str, Any]:
    """Verdicts: neutral when it should, recovery when it can, error back in the normal band."""
    post = (row.get("post") or {}).get("pos_rms_m")
    ref = nominal_pos_rms if nominal_pos_rms is not None else (row.get("pre") or {}).get("pos_rms_m")
    band = None if ref is None else max(case.band_x * ref, ref + 0.05)
    if case.expect_neutral is None:
        neutral_ok = True
    elif case.expect_neutral:
        neutral_ok = row.get("went_neutral") is True
    else:
        neutral_ok = row.get("neutral_latency_s") is None if case.action else not row.get("went_neutral")
    if case.action and case.action.startswith("reboot") and row.get("reboot_detected_s") is not None:
        neutral_ok = neutral_ok and bool(row["reboot_detected_s"])  # the reboot must be noticed
    v = {
        "band_m": band,
        "in_band": None if post is None or band is None else post <= band,
        "neutral_ok": neutral_ok,
        "recover_ok": (row.get("recovered", False) or not row.get("went_neutral")) if case.expect_recover
        else not row.get("recovered", False),
    }
    if any(f["kind"] == "time_step" for f in case.sensor):  # a clock step, read as one, never as a reboot
        v["clock_step_ok"] = bool(row.get("clock_step_s")) and not row.get("reboot_detected_s")
    if case.max_true_m is not None or case.max_true_deg is not None:  # scheduled sensor faults
        m, deg = row.get("true_excursion_m"), row.get("true_excursion_deg")
        v["excursion_ok"] = (m is not None and deg is not None
                             and (case.max_true_m is None or m <= case.max_true_m)
                             and (case.max_true_deg is None or deg <= case.max_true_deg))
    if row.get("startup_failed"):
        v.update(neutral_ok=None, recover_ok=None)
    v["pass"] = bool(not row.get("crashed") and not row.get("startup_failed") and v["neutral_ok"]
                     and v["recover_ok"] and (v["in_band"] is not False or not case.expect_band)
                     and v.get("excursion_ok", True) and v.get("clock_step_ok", True))
    return v


def repeat_seeds(base_seed: int, repeat: int) -> list[int | None]:
    """The plant's ``sim.seed`` of each repeat of a case: one run keeps the config's (None);
    repeats are independent draws of the impairments, seeds ``base_seed`` + 0, 1, ..."""
    return [None] if repeat <= 1 else [base_seed + k for k in range(repeat)]


Job = tuple[Case, "int | None", Path]  # a case, its impairment seed (None: the config's), its workdir


def matrix_jobs(names: list[str], workdir: Path, base_seed: int, repeat: int = 1,
                repeated: frozenset[str] | None = None) -> list[Job]:
    """The runs of the cases ``names`` (in the matrix's order); those in ``repeated`` (default:
    all) ``repeat`` times with their own seeds (:func:`repeat_seeds`), in ``NAME.rK``."""
    jobs: list[Job] = []
    for c in (c for c in CASES if c.name in names):
        seeds = repeat_seeds(base_seed, repeat) if repeated is None or c.name in repeated else [None]
        jobs += [(c, s, workdir / (c.name if len(seeds) == 1 else f"{c.name}.r{k + 1}")) for k, s in enumerate(seeds)]
    return jobs


def judge_rows(jobs: list[Job], rows: list[dict[str, Any]]) -> None:
    """Each row's ``verdict`` against its nominal's first run, and a repeat's ``repeat`` (1, 2, ...)."""
    post: dict[str, float | None] = {}
    for (case, _, _), row in zip(jobs, rows):
        post.setdefault(case.name, (row.get("post") or {}).get("pos_rms_m"))
    for k, ((case, seed, _), row) in enumerate(zip(jobs, rows)):
        if seed is not None:
            row["repeat"] = 1 + sum(1 for c, _, _ in jobs[:k] if c is case)
        row["verdict"] = judge(row, case, post.get(case.nominal))


def run_matrix(names: list[str], timing: Timing, workdir: Path, parallel: int = 2,
               base: str | Path = BASE, repeat: int = 1, repeated: frozenset[str] | None = None
               ) -> list[dict[str, Any]]:
    """Run the cases ``names`` (:func:`matrix_jobs`), ``parallel`` at once, and judge them."""
    from concurrent.futures import ThreadPoolExecutor

    base_seed = config_mod.load(config_mod.resolve_path(str(base))).sim.seed
    jobs = matrix_jobs(names, workdir, base_seed, repeat, repeated)
    with ThreadPoolExecutor(max_workers=parallel) as pool:
        rows = list(pool.map(lambda j: run_case(j[0], j[2], timing, base, j[1]), jobs))
    judge_rows(jobs, rows)
    return rows


def _fmt(v: Any, spec: str = ".3f") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v, spec) if isinstance(v, float) else str(v)


def _label(row: dict[str, Any]) -> str:
    """The case's name, with its impairment seed for a repeat."""
    return row["case"] + (f" seed {row['seed']}" if row.get("seed") is not None else "")


def repeat_summary(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per repeated case: runs, in band, passed, the steady RMS's range and the seeds."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        if r.get("seed") is None:
            continue
        d = out.setdefault(r["case"], {"runs": 0, "in_band": 0, "passed": 0, "pos_rms_m": [], "seeds": []})
        v = r.get("verdict", {})
        d["runs"] += 1
        d["in_band"] += v.get("in_band") is True
        d["passed"] += v.get("pass") is True
        d["pos_rms_m"].append((r.get("post") or {}).get("pos_rms_m"))
        d["seeds"].append(r["seed"])
    for d in out.values():
        vals = [x for x in d["pos_rms_m"] if x is not None]
        d["pos_rms_min_m"], d["pos_rms_max_m"] = (min(vals), max(vals)) if vals else (None, None)
    return out


def _load() -> str:
    """The 1-minute load average (``/proc/loadavg``), '?' where there is none."""
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:
        return "?"


def markdown(rows: list[dict[str, Any]], timing: Timing, command: str, load: tuple[str, str] = ("?", "?")) -> str:
    lines = [
        "# Robustness: fault matrix",
        "",
        f"Generated by `{command}` (do not edit by hand). Each case: the SITL plant (`auvftc sim`, realtime) "
        "and the service (`auvftc run`) as two processes over UDP on 127.0.0.1, base config "
        f"`config/{BASE}` with the service's failsafe (pose timeout 0.5 s, heartbeat timeout 3 s (the defaults), "
        "stop action neutral). Impairments (`sim.impair_in`/`impair_out`, both directions) last the "
        f"whole run; events are injected after {timing.pre_s:g} s of tracking and the run goes on "
        f"{timing.post_s:g} s after the fault ends. Steady error = RMS of the position error over the "
        f"last {timing.window_s:g} s; the normal band is max(2 x nominal, nominal + 0.05 m) (nominal: the case "
        f"'nominal' unless a case names another, 3 x where a case says so). Times are "
        f"on the service's clock, relative to the fault start. Realtime runs on a shared 2-core machine: load "
        f"average {load[0]} at the start and {load[1]} at the end (`cat /proc/loadavg`); "
        + ("a case with a seed was repeated (`--repeat`), each run with its own impairment draws (`sim.seed`). "
           if any(r.get("seed") is not None for r in rows) else
           "single runs, so a case near its band can pass or fail from run to run (`--repeat N` repeats each "
           "case on N impairment seeds). ")
        + "The chaos soak (a random sensor or link fault every "
        "minute for two hours, lockstep): [chaos.md](chaos.md).",
        "",
        "| case | fault | crashed | neutral | neutral after [s] | recovered | recovery [s] | steady pos RMS [m] "
        "| in band | lateness p99 / max [ms] | failsafe events | pass |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        v = r.get("verdict", {})
        ev = "; ".join([f"{e['t_s']:+.2f} s {e['from']}->{e['to']} ({e['reason']})" for e in r.get("events", [])[1:]]
                       + [f"{t:+.2f} s reboot detected" for t in r.get("reboot_detected_s") or []]
                       + [f"{t:+.2f} s clock step" for t in r.get("clock_step_s") or []])
        lines.append("| " + " | ".join([
            _label(r), r["description"], _fmt(r.get("crashed")), _fmt(r.get("went_neutral")),
            _fmt(r.get("neutral_latency_s"), ".2f"), _fmt(r.get("recovered")), _fmt(r.get("recovery_s"), ".2f"),
            _fmt((r.get("post") or {}).get("pos_rms_m")), _fmt(v.get("in_band")),
            f"{_fmt(r.get('lateness_p99_ms'), '.2f')} / {_fmt(r.get('lateness_max_ms'), '.1f')}",
            ev or "-", _fmt(v.get("pass"))]) + " |")
        if r.get("error"):
            lines.append(f"|  | harness error: {r['error']} | | | | | | | | | | |")
        if r.get("startup_failed"):
            lines.append(f"|  | start-up failed (exit {r.get('exit_code')}): `{r['startup_failed']}` "
                         "| | | | | | | | | | |")
    lines += [
        "",
        "Pose rejects, out-of-order fixes (older than the newest, given to the delay line) and ignored "
        "frames per case (service stats at exit):",
        "",
        "| case | pose rejects | out of order | link ignored | recorder error |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {_label(r)} | {_fmt(r.get('pose_rejects'))} | {_fmt(r.get('pose_out_of_order'))} "
                     f"| {_fmt(r.get('link_ignored'))} | {_fmt(r.get('recorder_error'))} |")
    sensor = [r for r in rows if "true_excursion_m" in r]
    if sensor:
        lines += ["", "Scheduled sensor faults (`sensors.faults` in the plant): the true excursion = the largest "
                  "true position / heading error (ground truth vs the reference, in the service's log) from the "
                  "fault start to the end of the run, minus the largest of the pre window:", "",
                  "| case | true excursion [m] | true excursion [deg] | target | met |", "|---|---|---|---|---|"]
        for r in sensor:
            case = next(c for c in CASES if c.name == r["case"])
            target = ", ".join(([f"< {case.max_true_m:g} m"] if case.max_true_m is not None else [])
                               + ([f"< {case.max_true_deg:g} deg"] if case.max_true_deg is not None else [])) or "-"
            lines.append(f"| {_label(r)} | {_fmt(r.get('true_excursion_m'))} "
                         f"| {_fmt(r.get('true_excursion_deg'), '.1f')} | {target} "
                         f"| {_fmt(r.get('verdict', {}).get('excursion_ok'))} |")
    lines += ["", "Hostile traffic (signing, floods, a second pilot, fuzzed input) and start-up: the tests "
              "listed in [security.md](security.md), not run by this command."]
    lines += ["", "Expected behaviour: impairments alone must not send the service neutral while pose keeps "
              "arriving within the pose timeout; a silence longer than the pose timeout must (and it must resume "
              "by itself when pose returns); a rebooted vehicle comes back disarmed, so the service holds "
              "neutral until an operator re-arms it (it never re-arms by itself).", ""]
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help=f"short phases and the cases {', '.join(QUICK)}")
    p.add_argument("--case", "--only", dest="only", nargs="+", metavar="NAME", choices=[c.name for c in CASES],
                   help="run only these cases")
    p.add_argument("--out", metavar="FILE", help="write the markdown table here (e.g. docs/robustness.md)")
    p.add_argument("--parallel", type=int, default=2, help="cases run at once (default 2)")
    p.add_argument("--workdir", metavar="DIR", help="keep configs and logs here (default: a temp dir)")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="run each case N times, each with its own impairment seed (sim.seed + 0 .. N-1, printed; "
                        "the nominal a case is judged against runs once unless named)")


def main(args: argparse.Namespace) -> int:
    """``auvftc faults``: the matrix against ``--config`` (default vehicle_realistic)."""
    base = str(config_mod.resolve_path(args.config)) if getattr(args, "config", None) else BASE
    config_mod.load(config_mod.resolve_path(base))  # a bad config is an error before any process starts
    names = args.only or (list(QUICK) if args.quick else [c.name for c in CASES])
    by_name = {c.name: c for c in CASES}
    refs = [by_name[n].nominal for n in names if n in by_name]  # every case's nominal runs too
    names = [*dict.fromkeys(r for r in ["nominal", *refs] if r not in names), *names]
    timing = QUICK_TIMING if args.quick else FULL_TIMING
    repeat = max(1, args.repeat)
    load0 = _load()
    with tempfile.TemporaryDirectory(prefix="auvftc-faults-") as tmp:
        rows = run_matrix(names, timing, Path(args.workdir or tmp), max(1, args.parallel), base, repeat,
                          frozenset(args.only or by_name))
    command = "auvftc faults" + (" --quick" if args.quick else "") + (
        f" --case {' '.join(args.only)}" if args.only else "") + (f" --repeat {repeat}" if repeat > 1 else "") + (
        f" --out {args.out}" if args.out else "")
    if args.out:
        Path(args.out).write_text(markdown(rows, timing, command, (load0, _load())))
    summary = repeat_summary(rows) if repeat > 1 else None
    if args.json:
        print(json.dumps({"timing": asdict(timing), "rows": rows, "load": [load0, _load()],
                          **({"repeats": summary} if summary else {})}))
    else:
        for r in rows:
            v = r.get("verdict", {})
            print(f"{_label(r):<16} pass {_fmt(v.get('pass')):<4} crashed {_fmt(r.get('crashed')):<4} "
                  f"neutral {_fmt(r.get('went_neutral')):<4} recovered {_fmt(r.get('recovered')):<4} "
                  f"post RMS {_fmt((r.get('post') or {}).get('pos_rms_m'))} m (band {_fmt(v.get('band_m'))} m)")
        for name, d in (summary or {}).items():
            print(f"{name}: {d['in_band']} of {d['runs']} in band, {d['passed']} of {d['runs']} pass; steady RMS "
                  f"{_fmt(d['pos_rms_min_m'])}-{_fmt(d['pos_rms_max_m'])} m (seeds {d['seeds'][0]}-{d['seeds'][-1]})")
    return 0 if all(r.get("verdict", {}).get("pass") for r in rows) else 1
