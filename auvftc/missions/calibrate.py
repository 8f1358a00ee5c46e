"""``auvftc calibrate``'s flight: the plan flown through the companion service, then identified.

It flies through ``auvftc run``'s ``Service``: the manoeuvre pilot replaces the tracking pilot, so the
link start-up (arming and MANUAL when ``link.arm_on_start`` / ``link.set_manual_on_start``,
otherwise it waits for the operator), the failsafe (neutral on a stale pose, a lost link, disarm),
the signals (SIGINT/SIGTERM: neutral, log finished; SIGUSR1 operator stop) and the MCAP log are the
service's. Any failsafe hold or operator stop after the plan started ends the plan. Then what was
flown is identified (``auvftc.tools.identify``) and the model file written, if at least one axis
has enough data (:func:`missing_data` says what the others lack).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service.calibration.manoeuvres import ManoeuvrePilot, SegmentResult
from auvftc.service.calibration.plan import MIN_SEGMENTS, Segment
from auvftc.service.codes import Code


def missing_data(plan: list[Segment], results: list[SegmentResult], axes: tuple[str, ...]) -> dict[str, str]:
    """Per configured axis that cannot be identified: what is missing (identification needs
    ``MIN_SEGMENTS`` excitations and, in all, identify's ``MIN_ACTIVE_S`` of force per axis)."""
    from auvftc.tools.identify import MIN_ACTIVE_S

    by_index = {s.index: s for s in plan}
    out = {}
    for axis in axes:
        flown = [r for r in results if by_index[r.index].axis == axis and by_index[r.index].excitation]
        total = sum(r.flown_s for r in flown)
        if len(flown) < MIN_SEGMENTS or total < MIN_ACTIVE_S - 1e-9:
            out[axis] = (f"{len(flown)} excitation segment{'s' * (len(flown) != 1)} flown for {total:.2f} s; "
                         f"identification needs {MIN_SEGMENTS} or more and {MIN_ACTIVE_S:g} s in all")
    return out


async def fly(cfg: Config, plan: list[Segment], lockstep: bool) -> tuple[dict[str, Any], ManoeuvrePilot]:
    """Fly the plan through the service; returns the service's stats and the pilot."""
    from auvftc.service.app import Service

    holder: dict[str, Any] = {}

    def event(text: str, level: str, statustext: bool) -> None:
        holder["service"].events(Code.CALIBRATION, text, level, statustext=statustext)

    pilot = ManoeuvrePilot(cfg, plan, on_event=event, on_finish=lambda: holder["service"].stop())
    service = Service(cfg, lockstep=lockstep, duration_s=None, pilot=pilot, run_name="calibrate")
    holder["service"] = service
    stats = await service.run()
    pilot.interrupted()
    return stats, pilot


def hold_reason(log: str) -> str | None:
    """The failsafe conditions of the service's last hold transition, from the log's ``/failsafe``
    topic (what ended a plan on a hold: the plan stops at its first hold)."""
    from auvftc.tools.logs.logread import LogError, scan

    try:
        items = scan(log, topics={"/failsafe"}).payloads("/failsafe")
    except LogError:
        return None
    holds = [d.get("reason") for _, d in items if d.get("to") in ("hold", "stopped")]
    return holds[-1] if holds else None


def report(cfg: Config, plan: list[Segment], stats: dict[str, Any], pilot: ManoeuvrePilot,
           mass_kg: float | None, out: Path, coriolis: bool = False) -> tuple[dict[str, Any], list[str], bool]:
    """What the flight gave, identified where there is enough data (the model file written to
    ``out``): the summary (``--json``), its lines, and whether it all succeeded (plan complete,
    every axis identified)."""
    from auvftc.tools.identify import header_lines, identify_logs, write_model

    st = pilot.state
    log = stats.get("log")
    if st.stop_reason == "failsafe" and log and st.stop_t is not None:
        why = hold_reason(log)
        if why:
            st.stop_text = f"calibrate: stopped: the service held neutral ({why}); the plan ended there"
    summary: dict[str, Any] = {
        "completed": st.stop_reason == "completed", "stop_reason": st.stop_reason or "not_started",
        "stop_text": st.stop_text, "segments_planned": len(plan), "segments": [r.row() for r in st.results],
        "max_distance_m": pilot.max_distance_m, "log": log, "model": None, "identify": None, "missing": {},
        "service": {k: stats.get(k) for k in ("ticks", "missed_deadlines", "failsafe_transitions", "pose")},
    }
    lines = [f"auvftc calibrate: {len(st.results)} of {len(plan)} segments flown"
             + ("" if st.stop_reason == "completed"
                else f"; {st.stop_text.removeprefix('calibrate: ') or 'the plan never started'}"),
             f"  log {log}"]
    early = [r for r in st.results if r.end in ("speed", "yaw_rate")]
    if early:
        lines.append("  ended early on the limits: " + ", ".join(f"#{r.index + 1} {r.end} after {r.flown_s:.2f} s"
                                                                  for r in early))
    missing = missing_data(plan, st.results, cfg.calibrate.axes)
    summary["missing"] = missing
    ok = summary["completed"]
    if log is None:
        lines.append("  no log was written: nothing to identify")
        ok = False
    elif len(missing) == len(cfg.calibrate.axes):
        lines.append("  not enough data to identify: " + "; ".join(f"{a}: {t}" for a, t in missing.items()))
        ok = False
    else:
        for axis, text in missing.items():
            lines.append(f"  warning: {axis} not identifiable: {text}")
        try:
            result = identify_logs([log], cfg, mass_kg, coriolis)
            write_model(result, out)
        except CommandError as exc:
            lines.append(f"  identification failed: {exc}")
            summary["identify_error"] = str(exc)
            ok = False
        else:
            summary["identify"] = result
            summary["model"] = str(out)
            lines += [f"  {line}" for line in header_lines(result)]
            lines.append(f"  model {out}")
        ok = ok and not missing
    return summary, lines, ok


def json_default(v: Any) -> Any:
    """``json.dumps(default=...)`` for the summary: numpy values as Python's, the rest as text."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)
