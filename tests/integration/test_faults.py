"""A few cases of the fault matrix (``python -m auvftc.tools.faults``) on short phases.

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

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from auvftc.tools import faults as F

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
    assert fz["went_neutral"] and 0.3 <= fz["neutral_latency_s"] <= 1.0, fz
    assert fz["recovered"] and fz["recovery_s"] < 1.0, fz
    assert fz["post"]["pos_rms_m"] <= band, fz
    assert any("pose_stale" in e["reason"] for e in fz["events"]), fz

    dup = rows["duplicate"]
    assert not dup["went_neutral"], dup
    assert dup["post"]["pos_rms_m"] <= band, (dup["post"], band)
    assert dup["pose_rejects"].get("stale", 0) > 0, dup

    rb = rows["reboot"]
    assert rb["went_neutral"] and not rb["recovered"], rb
    # the restarted plant's time_boot_ms went back: detected once, right when it came back (+2 s)
    assert len(rb["reboot_detected_s"]) == 1 and 2.0 <= rb["reboot_detected_s"][0] <= 4.0, rb
    assert rb["events"][-1]["to"] == "hold", rb
    assert F.judge(rb, cases["reboot"], None)["pass"]
