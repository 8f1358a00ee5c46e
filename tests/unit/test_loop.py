"""ControlLoop.tick and run() with a ManualClock: no sockets, no wall clock."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from auvftc.config import replace
from auvftc.contract import manual_control
from auvftc.schema import Config
from auvftc.service.clock import ManualClock
from auvftc.service.core.thrusters import LinearMap
from auvftc.service.core.tracking import TrackingPilot
from auvftc.service.failsafe import Failsafe
from auvftc.service.loop import ControlLoop, VehicleStatus
from auvftc.service.messages import PoseSample

MS = 1_000_000


class FakeRecorder:
    def __init__(self):
        self.messages: list[tuple[str, int, dict]] = []

    def write(self, topic, t_ns, payload):
        self.messages.append((topic, t_ns, payload))

    def write_tick(self, tick, t_ns, limits=None):
        self.messages.append(("tick", t_ns, {"hold": tick.hold, "tau": tick.tau.copy()}))

    def topic(self, name):
        return [p for t, _, p in self.messages if t == name]


class Rig:
    """A loop whose world is a few attributes: pose, heartbeat, time."""

    def __init__(self, **changes):
        self.cfg = replace(Config(), **{"trajectory.kind": "hold", **changes})
        self.clock = ManualClock()
        self.wall = 0.0
        self.pose: PoseSample | None = PoseSample(0, 1.0, 0.0, 0.0)
        self.vehicle = VehicleStatus(heartbeat_t=0.0, armed=True, custom_mode=19)
        self.sent: list = []
        self.rec = FakeRecorder()
        self.events: list[tuple[str, str]] = []
        self.healthy = 0
        self.loop = ControlLoop(self.cfg, self.clock, TrackingPilot(self.cfg, stick=True), Failsafe(self.cfg),
                                pose=lambda: self.pose, vehicle=self.vehicle, send=self.sent.append,
                                recorder=self.rec, event=lambda code, text, level: self.events.append((text, level)),
                                on_healthy=self._healthy, wall=lambda: self.wall)

    def _healthy(self):
        self.healthy += 1

    def tick_at(self, t_ms: int, pose_x: float | None = 1.0):
        self.clock.set(t_ms * MS)
        if pose_x is not None:
            self.pose = PoseSample(t_ms * MS, pose_x, 0.0, 0.0)
        return self.loop.tick(t_ms * MS)


def test_manual_control_scaling_and_clipping():
    lin = LinearMap([100.0, 100.0, 25.0])
    stick, produced = lin.solve([50.0, -250.0, 2.5])
    m = manual_control(stick, target=7)
    assert (m.target, m.x, m.y, m.z, m.r, m.buttons) == (7, 500, -1000, 500, 100, 0)
    assert produced.tolist() == [50.0, -100.0, 2.5]  # what the vehicle gets: clipped at full stick
    assert manual_control(lin.solve([0.04, -0.04, 0.0])[0], 1).x == 0


def test_tick_tracks_sends_one_setpoint_and_records():
    r = Rig()
    out = r.tick_at(0)
    assert out is not None and not out.hold and out.finite
    (sp,) = r.sent
    assert sp.get_type() == "MANUAL_CONTROL" and sp.target == 1 and sp.z == 500
    expected = np.clip(np.rint(out.tau / np.array(r.cfg.actuation.full_scale) * 1000), -1000, 1000)
    assert [sp.x, sp.y, sp.r] == list(expected)
    assert sp.x < 0  # 1 m north of a hold at the origin: push south
    assert r.rec.topic("/failsafe") == [{"from": "waiting", "to": "tracking", "reason": "clear", "code": "clear",
                                         "codes": []}]
    (lp,) = r.rec.topic("/loop")
    assert lp["tick"] == 0 and lp["lateness_ms"] == 0.0 and lp["missed"] == 0 and lp["compute_us"] > 0
    assert r.healthy == 1


def test_stale_pose_sends_neutral_and_holds_then_resumes():
    r = Rig()
    for k in range(5):
        r.tick_at(20 * k)
    r.sent.clear()
    out = r.tick_at(80 + 600, pose_x=None)  # last pose 600 ms old > 0.5 s
    assert out.hold and np.all(out.tau == 0)
    assert (r.sent[-1].x, r.sent[-1].y, r.sent[-1].r) == (0, 0, 0)
    assert r.events[-1] == ("failsafe tracking -> hold: pose_stale", "warning")
    out = r.tick_at(700)
    assert not out.hold and r.sent[-1].x != 0
    assert [f["to"] for f in r.rec.topic("/failsafe")] == ["tracking", "hold", "tracking"]
    hold = r.rec.topic("/failsafe")[1]
    assert (hold["code"], hold["codes"], r.rec.topic("/failsafe")[2]["code"]) == ("pose_stale", ["pose_stale"], "clear")


def test_no_controller_before_the_first_pose():
    r = Rig()
    r.pose = None
    assert r.loop.tick(0) is None
    assert (r.sent[0].x, r.sent[0].y, r.sent[0].r) == (0, 0, 0)
    assert not r.loop.pilot.started and r.rec.topic("tick") == []


def test_heartbeat_loss_is_judged_on_wall_time():
    r = Rig()
    r.tick_at(0)
    r.wall = 3.5
    assert r.tick_at(20).hold
    r.vehicle.heartbeat_t = 3.4
    assert not r.tick_at(40).hold


def test_other_traffic_keeps_the_link_alive_within_the_heartbeat_grace():
    """A lossy link drops heartbeats while the pose arrives: not a lost link until the grace is over."""
    v = VehicleStatus(heartbeat_t=0.0, message_t=3.9, heartbeat_grace_s=6.0)
    assert v.heartbeat_age_s(4.0) == pytest.approx(0.1)
    v.message_t = 6.9
    assert v.heartbeat_age_s(7.0) == 7.0  # the last HEARTBEAT is older than the grace: its own age
    assert VehicleStatus(heartbeat_t=0.0, message_t=3.9).heartbeat_age_s(4.0) == 4.0  # no grace: the HEARTBEAT alone


@pytest.mark.parametrize("lockstep", [False, True])
def test_stop_action_stop_stops_sending(lockstep):
    """Realtime: a stopped service sends nothing. Lockstep: the plant advances only on an answer,
    so a stopped service answers every step with neutral (sending nothing froze sim time and the
    run never reached its end)."""
    r = Rig(**{"failsafe.stop_action": "stop", "failsafe.stop_timeout_s": 1.0})
    r.loop.lockstep = lockstep
    r.tick_at(0)
    r.vehicle.armed = False
    r.tick_at(20)
    n = len(r.sent)
    r.tick_at(1100)
    r.tick_at(1120)
    assert r.loop.failsafe.state == "stopped" and len(r.sent) == n + (2 if lockstep else 0)
    assert all((m.x, m.y, m.r) == (0, 0, 0) and m.aux6 != 0 for m in r.sent[n:])


async def settle():
    for _ in range(5):
        await asyncio.sleep(0)


def test_run_ticks_on_absolute_deadlines_and_skips_missed():
    r = Rig()

    async def go():
        task = asyncio.create_task(r.loop.run(duration_s=0.2))
        await settle()  # first tick at t = 0
        for _ in range(3):
            r.clock.advance(20 * MS)
            await settle()
        r.clock.advance(70 * MS)  # 130 ms: deadlines 80 and 100 missed, 120 is 10 ms late
        await settle()
        for t_ms in (140, 160, 180, 200):
            r.clock.set(t_ms * MS)
            await settle()
        await asyncio.wait_for(task, 1.0)

    asyncio.run(go())
    loops = r.rec.topic("/loop")
    assert [lp["t_sched_ns"] // MS for lp in loops] == [0, 20, 40, 60, 120, 140, 160, 180]
    assert loops[4]["missed"] == 2 and loops[4]["lateness_ms"] == pytest.approx(10.0)
    assert r.loop.missed == 2 and r.loop.ticks == 8


def _run_with_pose_stream(r: Rig, duration_ms: int, until_ms: int) -> list[dict]:
    """``run()`` over ``duration_ms`` in 1 ms clock steps, a fresh pose at 13 ms past every 20 ms
    (as the app reports its arrival) until ``until_ms``; returns the /loop records."""

    async def go():
        task = asyncio.create_task(r.loop.run(duration_s=duration_ms / 1000))
        for t_ms in range(0, duration_ms + 1):
            r.clock.set(t_ms * MS)
            if t_ms % 20 == 13 and t_ms < until_ms:
                r.pose = PoseSample(t_ms * MS, 1.0, 0.0, 0.0, boot_ms=t_ms, yaw_boot_ms=t_ms)
                r.loop.pose_arrived()
            for _ in range(20):
                await asyncio.sleep(0)
        await asyncio.wait_for(task, 1.0)

    asyncio.run(go())
    return r.rec.topic("/loop")


def test_pose_schedule_locks_onto_the_pose_stream_and_falls_back_to_deadlines():
    """controller.schedule: pose. A 50 Hz pose stream 13 ms out of phase with the loop's start:
    within a few ticks every tick starts at the pose's arrival (acting on it at once, not up to a
    period later), one per period; when the stream stops, ticks go on at deadlines a period apart."""
    r = Rig()
    assert r.loop.phased  # the default
    loops = _run_with_pose_stream(r, 1000, until_ms=700)
    starts = [lp["t_sched_ns"] / MS for lp in loops]
    assert len(loops) in (50, 51) and r.loop.missed == 0
    locked = [lp for lp in loops if 100 * MS <= lp["t_sched_ns"] < 690 * MS]
    assert locked and all(lp["trigger"] == "pose" and lp["t_sched_ns"] // MS % 20 == 13 for lp in locked)
    assert all(lp["lateness_ms"] == 0 for lp in locked)
    after = [t for t, lp in zip(starts, loops) if t > 720]
    assert all(lp["trigger"] == "deadline" for lp in loops if lp["t_sched_ns"] > 720 * MS)
    assert np.allclose(np.diff(after), 20.0) and len(after) >= 12
    stats = r.loop.latency_stats()
    assert stats["schedule"] == "pose" and stats["pose_ticks"] >= len(locked)


def test_fixed_schedule_ignores_the_pose_stream():
    r = Rig(**{"controller.schedule": "fixed"})
    assert not r.loop.phased
    loops = _run_with_pose_stream(r, 200, until_ms=200)
    assert [lp["t_sched_ns"] // MS for lp in loops] == list(range(0, 200, 20))
    assert {lp["trigger"] for lp in loops} == {"deadline"}


def test_resend_repeats_the_last_setpoint():
    r = Rig()
    r.tick_at(0)
    r.loop.resend()
    assert len(r.sent) == 2 and r.sent[0] is r.sent[1]
