"""The run's stats, what ``auvftc run`` prints as JSON when it stops (docs/mavlink.md): ticks and
deadlines, the failsafe, the pose decoder, the link, command conflicts, the vehicle (reboots, rates,
STATUSTEXTs, origin resets), its clock, the delay compensation, the schedule, the velocity used,
the current estimate, the collector, the recorder."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from auvftc.service.app import Service


def run_stats(svc: Service) -> dict[str, Any]:
    """Read from the service's pieces at the end of :meth:`Service.run`."""
    files, loop, pilot, pose = svc.recorder_stats["files"], svc.loop, svc.loop.pilot, svc.pose
    since = svc.tracking_since
    return {"event": "stopped", "log": files[-1] if files else None, "ticks": loop.ticks,
            "missed_deadlines": loop.missed,
            "failsafe_transitions": len(svc.failsafe.transitions),
            "failsafe_state": svc.failsafe.state,
            "pose": {"accepted": pose.accepted, "rejects": dict(pose.rejects), "out_of_order": pose.out_of_order,
                     "relocations": pose.relocations, "coasting_ticks": loop.coasting},
            "link": None if svc.link is None else svc.link.stats(), "conflicts": svc.authority.conflicts,
            "conflict_sources": sorted(svc.authority.sources), "setpoints_suppressed": svc.setpoints_suppressed,
            "reboots": svc.monitor.reboots, "rates_hz": svc.streams.rates.achieved,
            "statustexts": svc.monitor.statustexts, "origin_resets": svc.monitor.resets,
            "reanchors": svc.anchor.reanchors,
            "vehicle_time": svc.time.stats(svc.monitor.clock_steps),
            "delay_compensation": pilot.delay_stats(), "schedule": loop.latency_stats(),
            "velocity": {"source": svc.cfg.observer.velocity_source, "ticks": dict(pilot.velocity_ticks),
                         "accepted": svc.velocity.accepted, "rejects": dict(svc.velocity.rejects)},
            "current": pilot.current_stats(),
            "gc": svc.gc.stats(),
            "tracking_wall_s": None if since is None else time.monotonic() - since,
            "recorder": svc.recorder_stats}
