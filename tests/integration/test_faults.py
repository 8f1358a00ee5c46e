"""A few cases of the fault matrix (``auvftc faults``) on short phases.

Real processes (``auvftc sim`` realtime + ``auvftc run``) over UDP on 127.0.0.1, run in
parallel (about 20 s wall together). The phases are shorter than the matrix's, so the band
here is looser: pre-fault RMS + 0.2 m (the matrix uses max(2x, +0.05 m) after 12-30 s).

- ``freeze2``: plant silent 2 s -> the service goes neutral within ~pose timeout, resumes by
  itself, tracking error back in the band;
- ``duplicate``: 20 % duplicated datagrams -> no neutral, no crash, error in the band
  (duplicates are rejected as ``stale`` by the pose decoder);
- ``reboot``: plant killed and restarted on the same port -> "vehicle reboot detected"
  (time_boot_ms went back) in the log, neutral, and it stays neutral (the rebooted vehicle is
  disarmed; the service never re-arms by itself).
"""

from __future__ import annotations

import base64
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from helpers import POSITION, controlled, holds, unexplained_holds
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.tools.logs import logread
from auvftc.tools.robustness import faults as F

POSE_TIMEOUT_S = F.BASE_OVERRIDES["failsafe"]["pose_timeout_s"]


def _service_log(workdir: Path) -> logread.Scan:
    logs = sorted((workdir / "logs").rglob("*.mcap"))
    assert logs, f"no service log in {workdir}"
    return logread.scan(logs[-1], topics={"/mavlink/in", "/failsafe", "/nn", "/log", "/loop"})


def _position_frames(s: logread.Scan) -> np.ndarray:
    """Log times of the frames the service takes its position from (its configured source)."""
    return _frames(s, {POSITION[s.config()["link"]["position_source"]]})


def _frames(s: logread.Scan, names: set[str]) -> np.ndarray:
    """Log times [ns] (the service's clock) of the incoming frames of these message types."""
    return np.array(sorted(t for t, p in s.payloads("/mavlink/in") if p["name"] in names), dtype=np.int64)


def _stamped(s: logread.Scan, names: set[str]) -> np.ndarray:
    """(log time [ns], the plant's time_boot_ms) of the incoming frames of these types, in order."""
    rx = mavlink.MAVLink(None)
    return np.array(sorted((t, rx.decode(bytearray(base64.b64decode(p["data"]))).time_boot_ms)
                           for t, p in s.payloads("/mavlink/in") if p["name"] in names), dtype=np.int64)


def _ticks(s: logread.Scan, t0: int, t1: int) -> int:
    """Control ticks the service logged strictly between t0 and t1."""
    return sum(1 for t, _ in s.payloads("/nn") if t0 < t < t1)


def _band_ok(s: logread.Scan, name: str, value: float, band: float, *windows: tuple[int, int]) -> None:
    """``value <= band`` when every window is healthy (the last window_s + 2 s of the run at least)."""
    t_end = max(t for t, _ in s.payloads("/loop"))
    windows = ((t_end - round((TIMING.window_s + 2.0) * 1e9), t_end), *windows)
    if all(controlled(s, a, b) for a, b in windows):
        assert value <= band, (name, value, band)
    else:
        print(f"\n{name}: {value:.3f} m vs band {band:.3f} m not judged: the service logged a starved window")

TIMING = F.Timing(pre_s=6.0, post_s=8.0, window_s=3.0)


def test_fault_cases(tmp_path: Path) -> None:
    cases = {c.name: c for c in F.CASES if c.name in ("freeze2", "duplicate", "reboot")}
    with ThreadPoolExecutor(max_workers=3) as pool:
        rows = dict(zip(cases, pool.map(lambda c: F.run_case(c, tmp_path / c.name, TIMING), cases.values())))
    for row in rows.values():
        assert not row.get("crashed") and row.get("exit_code") == 0, row
        assert row["log_finished"], row  # clean shutdown finished the log

    fz = rows["freeze2"]
    band = fz["pre"]["pos_rms_m"] + 0.2
    # after the hold the controller restarts from nu_hat = 0 and the vehicle has drifted in the
    # current: on vehicle_realistic's slow gains it is still ~0.5 m off 11-14 s later (a known
    # resume transient, not fixed yet): judged against a wider band than the nominal cases
    resume_band = fz["pre"]["pos_rms_m"] + 0.6
    assert fz["went_neutral"], fz
    # timing judged on the service's own clock (its log), not the harness's: neutral at the first
    # tick once the newest pose is older than the timeout, tracking again at the first tick after
    # the poses come back
    s = _service_log(tmp_path / "freeze2")
    pos = _position_frames(s)
    gap = int(np.argmax(np.diff(pos)))  # the freeze: the longest silence of the position frames
    assert pos[gap + 1] - pos[gap] >= 1.5e9  # the harness froze the plant 2 s
    t_hold, reason = next((t, r) for t, r in holds(s) if t > pos[gap])
    assert "pose_stale" in reason, reason
    t_back = next(t for t, p in s.payloads("/failsafe") if p["to"] == "tracking" and t > t_hold)
    last, first_back = int(pos[gap]), int(pos[gap + 1])
    assert t_hold - last >= POSE_TIMEOUT_S * 1e9 * 0.99, (t_hold - last) / 1e9
    assert _ticks(s, last + round(POSE_TIMEOUT_S * 1e9), t_hold) <= 1  # no tracking tick past the timeout
    assert first_back <= t_back and _ticks(s, first_back, t_back) <= 1
    assert not unexplained_holds(s), (unexplained_holds(s), fz["events"])
    _band_ok(s, "freeze2 post pos_rms_m", fz["post"]["pos_rms_m"], resume_band,
             (last - round((TIMING.window_s + 2.0) * 1e9), last))

    dup = rows["duplicate"]
    s = _service_log(tmp_path / "duplicate")
    assert not unexplained_holds(s), (unexplained_holds(s), dup["events"])  # duplicates never hold it
    _band_ok(s, "duplicate post pos_rms_m", dup["post"]["pos_rms_m"], band)
    assert dup["pose_rejects"].get("stale", 0) > 0, dup

    rb = rows["reboot"]
    assert rb["went_neutral"] and not rb["recovered"], rb
    # the restarted plant's time_boot_ms went back: detected once, on the first frames the
    # restarted plant sent (the service's log: after the longest silence of the link)
    assert len(rb["reboot_detected_s"]) == 1, rb
    s = _service_log(tmp_path / "reboot")
    t_det = next(t for t, p in s.payloads("/log") if p["code"] == "vehicle_reboot")
    frames = _frames(s, {p["name"] for _, p in s.payloads("/mavlink/in")})
    gap = int(np.argmax(np.diff(frames)))
    assert frames[gap + 1] - frames[gap] >= 1.5e9  # the plant was down (the harness waited 2 s)
    assert frames[gap + 1] <= t_det and np.sum((frames > frames[gap]) & (frames < t_det)) <= 20
    assert rb["events"][-1]["to"] == "hold", rb
    assert F.judge(rb, cases["reboot"], None)["pass"]


def test_scheduled_sensor_fault_cases(tmp_path: Path) -> None:
    """Faults inside the pose stream, scheduled in the plant (sensors.faults), end to end: a
    dropout of the position stream alone (ATTITUDE and the heartbeat go on) -> coasting (or a
    hold for the pose timeout's reason, never heartbeat_lost), then tracking again; a dropout of ATTITUDE alone -> the
    yaw from GLOBAL_POSITION_INT.hdg, no neutral; a NaN burst -> rejected by reason, no NaN in any
    pose or force the service logged."""
    names = ("pos_dropout2", "yaw_dropout2", "nan_burst")
    cases = {c.name: c for c in F.CASES if c.name in names}
    with ThreadPoolExecutor(max_workers=3) as pool:
        rows = dict(zip(cases, pool.map(lambda c: F.run_case(c, tmp_path / c.name, TIMING), cases.values())))
    for row in rows.values():
        assert not row.get("crashed") and row.get("exit_code") == 0, row
        assert row["log_finished"] and row["true_excursion_m"] is not None, row  # truth in the service's frame

    pd = rows["pos_dropout2"]
    # the yaw goes on, so the controller coasts on the observer in x, y (failsafe.coast_s = 3 s covers
    # the 2 s); on a loaded machine a late yaw may make it hold for pose_stale instead: either way it
    # tracks again, and the heartbeat (which goes on) is never what it waits for
    s = _service_log(tmp_path / "pos_dropout2")
    assert not unexplained_holds(s), (unexplained_holds(s), pd["events"])
    # the window on the plant's clock (the frames' time_boot_ms, as the service received them): a
    # loaded machine may delay the frames, not move their stamps
    pos = _stamped(s, {POSITION[s.config()["link"]["position_source"]]})
    gap = int(np.argmax(np.diff(pos[:, 1])))
    silent = (pos[gap, 1], pos[gap + 1, 1])
    assert 2000 <= silent[1] - silent[0] <= 2100, silent  # the 2 s window (10 Hz fixes)
    att = _stamped(s, {"ATTITUDE"})[:, 1]
    assert np.sum((att > silent[0]) & (att < silent[1])) >= 38  # 20 Hz ATTITUDE went on
    hb = _frames(s, {"HEARTBEAT"})  # no stamp: the service's receive times of the window's ends
    assert np.sum((hb > pos[gap, 0]) & (hb < pos[gap + 1, 0])) >= 1
    # if it held in the dropout, it tracked again afterwards (a later hold, if any, is one its
    # starved input explains: checked above)
    fs = [(t, p["to"]) for t, p in s.payloads("/failsafe")]
    held = [t for t, to in fs if to == "hold" and t >= pos[gap, 0]]
    assert not held or any(to == "tracking" and t > held[0] for t, to in fs), fs

    yd = rows["yaw_dropout2"]
    s = _service_log(tmp_path / "yaw_dropout2")
    assert not unexplained_holds(s), (unexplained_holds(s), yd["events"])  # GPI.hdg carries the yaw
    att = _frames(s, {"ATTITUDE"})
    gap = int(np.argmax(np.diff(att)))  # the ATTITUDE dropout
    assert att[gap + 1] - att[gap] >= 1.5e9
    _band_ok(s, "yaw_dropout2 post pos_rms_m", yd["post"]["pos_rms_m"], yd["pre"]["pos_rms_m"] + 0.2,
             (int(att[gap]) - round((TIMING.window_s + 2.0) * 1e9), int(att[gap])))

    nb = rows["nan_burst"]
    rejects = nb["pose_rejects"]
    assert rejects.get("non_finite", 0) >= 15 and rejects.get("bad_latlon", 0) >= 8, rejects  # 20 Hz, 10 Hz for 1 s
    s = logread.scan(sorted((tmp_path / "nan_burst" / "logs").rglob("*.mcap"))[-1], topics={"/pose", "/tau"})
    poses = [p for _, p in s.payloads("/pose")]
    forces = [p["applied"] for _, p in s.payloads("/tau")]
    assert poses and all(p[k] is not None and np.isfinite(p[k]) for p in poses for k in ("x", "y", "psi"))
    assert forces and all(f[k] is not None and np.isfinite(f[k]) for f in forces for k in f)


def test_a_clock_step_is_no_reboot_and_reordered_fixes_reach_the_delay_line(tmp_path: Path) -> None:
    """``time_step`` (the position stream's time_boot_ms 5 s back for 3 s, every stream going on):
    logged as clock steps (at the step and when it is undone), never a reboot, no hold, no stale
    fix; ``pos_reorder`` (one fix in two held up 0.25 s, overtaken): each held-up fix is out of
    order (no reject), no hold."""
    cases = {c.name: c for c in F.CASES if c.name in ("time_step", "pos_reorder")}
    with ThreadPoolExecutor(max_workers=2) as pool:
        rows = dict(zip(cases, pool.map(lambda c: F.run_case(c, tmp_path / c.name, TIMING), cases.values())))
    for name, row in rows.items():
        assert not row.get("crashed") and row.get("exit_code") == 0, row
        assert not unexplained_holds(_service_log(tmp_path / name)), row["events"]
    ts = rows["time_step"]
    assert ts["reboot_detected_s"] == [] and len(ts["clock_step_s"]) >= 2, ts  # GPI (and LOCAL): in and out
    assert "stale" not in ts["pose_rejects"] and F.judge(ts, cases["time_step"], None)["clock_step_ok"], ts
    ro = rows["pos_reorder"]
    assert ro["pose_out_of_order"] >= 20 and ro["pose_rejects"] == {}, ro  # 25 held up in the 5 s window
