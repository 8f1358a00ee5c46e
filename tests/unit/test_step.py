"""The control step (service/step.py) on its own: inputs in, decisions out; no clock, no loop.

Each test feeds the step poses, freshness and link states as plain values at chosen instants and
checks what it decided: track, coast or hold, the stick it hands out, the re-anchoring after a
relocation, the late fixes it passes on. The pilot is the real TrackingPilot (a subclass that also
notes the late fixes it is given).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvftc.config import replace
from auvftc.schema import Config
from auvftc.service.core.tracking import TrackingPilot
from auvftc.service.failsafe import Failsafe
from auvftc.service.messages import PoseSample
from auvftc.service.step import LINK_OK, NEUTRAL, ControlStep, LateFix, Link, PoseTiming

MS = 1_000_000
PERIOD = 20 * MS  # 50 Hz
LATE = 50 * MS  # a fix older than this is late (2.5 intervals of a 20 ms stream)


class NotingPilot(TrackingPilot):
    def __init__(self, cfg: Config):
        super().__init__(cfg, stick=True)
        self.lates: list[tuple] = []

    def late_fix(self, taken, value, yaw=False):
        self.lates.append((taken, value, yaw))
        super().late_fix(taken, value, yaw)


def make(**changes) -> ControlStep:
    cfg = replace(Config(), **{"trajectory.kind": "hold", **changes})
    return ControlStep(cfg, NotingPilot(cfg), Failsafe(cfg))


def pose(t_ns: int, x: float = 1.0, psi: float = 0.0, epoch: int = 0, jump=(0.0, 0.0, 0.0)) -> PoseSample:
    return PoseSample(t_ns, x, 0.0, psi, epoch=epoch, jump=jump)


def timing(yaw_ns: int | None, gating=None, psi: float = 0.0) -> PoseTiming:
    return PoseTiming(LATE, LATE, None if yaw_ns is None else (psi, yaw_ns), gating)


def track(s: ControlStep, ticks: int = 5) -> int:
    """Fresh poses every period from 0: the step tracks; returns the next tick's time."""
    for k in range(ticks):
        now = k * PERIOD
        r = s(now / 1e9, now, pose(now), LINK_OK, timing=timing(now))
        assert r.decision.track and not r.coast
    return ticks * PERIOD


def test_a_fresh_pose_tracks_with_the_pilots_stick():
    s = make()
    r = s(0.0, 0, pose(0), LINK_OK, timing=timing(0))
    assert r.decision.state == "tracking" and r.decision.transition.reason == "clear"
    assert r.out is not None and not r.out.hold and r.stick is r.out.stick
    assert r.stick[0] < 0  # 1 m north of a hold at the origin: push south


def test_a_stale_pose_holds_with_the_neutral_stick_then_resumes():
    s = make()
    now = track(s)
    last = pose(now - PERIOD)
    r = s(0.6, 600 * MS, last, LINK_OK)  # 600 ms old > pose_timeout_s 0.5, no freshness to coast on
    assert r.decision.state == "hold" and r.decision.reasons == ("pose_stale",)
    assert r.stick is NEUTRAL and r.out.hold and np.all(r.out.tau == 0)
    r = s(0.62, 620 * MS, pose(620 * MS), LINK_OK)
    assert r.decision.track and r.stick is r.out.stick and not r.out.hold


def test_a_late_fix_coasts_on_the_prediction_until_the_pose_timeout():
    s = make()
    now = track(s)
    fix = pose(now - PERIOD)  # the position stops; no yaw either
    coasted = []
    for k in range(40):
        t = now + k * PERIOD
        r = s(t / 1e9, t, fix, LINK_OK, timing=timing(fix.t_ns))
        coasted.append((r.coast, r.decision.track, t - fix.t_ns))
    # late after 50 ms: coast (still tracking) up to the pose timeout, then the stale pose holds
    assert all(c and tr for c, tr, age in coasted if LATE < age <= 500 * MS)
    assert all(not c and tr for c, tr, age in coasted if age <= LATE)
    assert all(not c and not tr for c, tr, age in coasted if age > 500 * MS)
    assert s.coasting == sum(c for c, _, _ in coasted)


def test_a_position_dropout_with_the_yaw_alive_coasts_on_the_fresh_yaw():
    s = make()
    now = track(s)
    fix = pose(now - PERIOD)
    holds_at = None
    for k in range(250):
        t = now + k * PERIOD
        r = s(t / 1e9, t, fix, LINK_OK, timing=timing(t, psi=0.3))  # the yaw keeps arriving
        if t - fix.t_ns > LATE:
            assert r.coast == r.decision.track
            if r.decision.track:
                assert r.out.eta[2] == pytest.approx(0.3)  # the fresh yaw, not the frozen pose's
        if not r.decision.track and holds_at is None:
            holds_at = t - fix.t_ns
    # the failsafe judged the yaw's age: no hold until the pose timeout + coast_s (3 s) has passed
    assert holds_at == pytest.approx(3.5e9, abs=PERIOD)


def test_past_coast_s_a_position_dropout_holds_the_heading_until_the_yaw_stops_too():
    """failsafe.hold_heading: the hold after the coast sends the pilot's yaw moment on the gate's
    fresh yaw (surge and sway neutral); once the yaw is late as well, neutral."""
    s = make(**{"failsafe.hold_heading": True})
    now = track(s)
    fix = pose(now - PERIOD)
    held = []
    for k in range(200):
        t = now + k * PERIOD
        r = s(t / 1e9, t, fix, LINK_OK, timing=timing(t, psi=0.3))  # the yaw keeps arriving, 0.3 rad off
        if not r.decision.track:
            held.append(r)
    assert len(held) > 20 and all(r.decision.heading and r.out.eta[2] == pytest.approx(0.3) for r in held)
    assert all(r.stick is r.out.stick and r.stick[0] == r.stick[1] == 0 and r.stick[2] != 0 for r in held)
    assert held[-1].stick[2] < 0  # (first braking the rate the coast left) turning back to the mission's 0
    t = now + 200 * PERIOD
    r = s(t / 1e9, t, fix, LINK_OK, timing=timing(t - 2 * LATE, psi=0.3))  # the yaw stopped as well
    assert r.decision.state == "hold" and not r.decision.heading and r.stick is NEUTRAL


def test_gated_fixes_coast_for_coast_s_then_hold():
    s = make()
    now = track(s)
    accepted = pose(now - PERIOD)
    first = now
    states = []
    for k in range(200):
        t = now + k * PERIOD
        # rejected fixes keep coming (their age is what the failsafe judges), no yaw to coast on after
        r = s(t / 1e9, t, accepted, LINK_OK, timing=timing(None, gating=(first, t)))
        states.append((t - first, r.coast, r.decision.track))
    assert all(c and tr for age, c, tr in states if age <= 3.0e9)  # coast_s
    # then the age is the accepted fix's, long stale: hold
    assert all(not tr for age, c, tr in states if age > 3.0e9)


def test_a_lost_link_holds_neutral_and_before_the_start_the_pilot_does_not_tick():
    s = make()
    r = s(0.0, 0, pose(0), Link(None))
    assert r.decision.reasons == ("heartbeat_lost",) and r.out is None and r.stick is NEUTRAL
    assert not s.pilot.started
    r = s(0.02, PERIOD, pose(PERIOD), Link(0.0, armed=True, manual=False))
    assert r.decision.reasons == ("not_manual",) and r.out is None
    r = s(0.04, 2 * PERIOD, pose(2 * PERIOD), Link(0.0, operator_stop=True))
    assert r.decision.reasons == ("operator_stop",) and r.stick is NEUTRAL
    now = track(s)
    r = s(now / 1e9, now, pose(now), Link(9.0))  # heartbeat 9 s old, after the start: hold, the pilot ticks
    assert r.decision.state == "hold" and r.out is not None and r.out.hold and r.stick is NEUTRAL


def test_no_pose_holds_and_does_not_tick():
    s = make()
    r = s(0.0, 0, None, LINK_OK)
    assert r.decision.reasons == ("pose_missing",) and r.out is None and r.stick is NEUTRAL


def test_a_non_finite_output_is_reported_and_held():
    s = make()
    now = track(s)
    r = s(now / 1e9, now, pose(now, x=math.nan), LINK_OK)
    assert not r.out.finite and r.stick is NEUTRAL
    now += PERIOD
    r = s(now / 1e9, now, pose(now), LINK_OK)
    assert r.decision.state == "hold" and "non_finite" in r.decision.reasons


def test_a_relocation_re_anchors_and_a_relocation_back_cancels_the_offset():
    s = make()
    for k in range(3):  # the first epoch only anchors
        r = s(k * PERIOD / 1e9, k * PERIOD, pose(k * PERIOD, epoch=3), LINK_OK)
        assert r.relocation is None and r.decision.track
    now = 3 * PERIOD
    r = s(now / 1e9, now, pose(now, x=9.0, epoch=4, jump=(8.0, -1.0, 0.1)), LINK_OK)
    assert r.relocation is not None and r.relocation.shift
    assert r.relocation.jump.tolist() == [8.0, -1.0, 0.1]
    assert s.pilot.offset.tolist() == [8.0, -1.0, 0.0]  # the heading is never shifted
    assert r.relocation.offset.tolist() == [8.0, -1.0, 0.0]
    assert r.out.e[0] == pytest.approx(1.0)  # the reference moved with the pose: the error as before (1 m)
    now += PERIOD
    r = s(now / 1e9, now, pose(now, x=9.0, epoch=4), LINK_OK)
    assert r.relocation is None  # the same epoch: nothing to do
    now += PERIOD
    r = s(now / 1e9, now, pose(now, epoch=5, jump=(-8.3, 1.2, 0.0)), LINK_OK)  # back, within the noise
    assert r.relocation.jump[:2].tolist() == [-8.0, 1.0]
    assert s.pilot.offset.tolist() == [0.0, 0.0, 0.0]


def test_with_the_origin_configured_a_relocation_keeps_the_frame():
    s = make(**{"link.origin_lat_deg": 47.0, "link.origin_lon_deg": 8.0})
    s(0.0, 0, pose(0), LINK_OK)
    r = s(0.02, PERIOD, pose(PERIOD, x=9.0, epoch=1, jump=(8.0, 0.0, 0.0)), LINK_OK)
    assert r.relocation is not None and not r.relocation.shift
    assert s.pilot.offset.tolist() == [0.0, 0.0, 0.0]


def test_late_fixes_of_the_epoch_reach_the_pilot_only_while_tracking():
    s = make(**{"observer.delay_compensation": True})
    now = track(s)
    fixes = (LateFix(0.05, (1.0, 0.0), False, 0), LateFix(None, (1.0, 0.0), False, 0),  # no instant
             LateFix(0.05, (0.1,), True, 0), LateFix(0.05, (1.0, 0.0), False, 7))  # another epoch
    s(now / 1e9, now, pose(now), LINK_OK, late=fixes)
    assert s.pilot.lates == [(0.05, (1.0, 0.0), False), (0.05, (0.1,), True)]
    now += PERIOD
    s(now / 1e9, now, pose(now), Link(None), late=fixes)  # holding: not used
    assert len(s.pilot.lates) == 2


def test_the_instants_are_asked_for_the_yaw_the_tick_uses():
    s = make()
    now = track(s)
    asked = []

    def taken(gate_yaw: bool) -> tuple[float, float]:
        asked.append(gate_yaw)
        return (now / 1e9, now / 1e9)

    s(now / 1e9, now, pose(now), LINK_OK, timing=timing(now), taken=taken)
    fix = pose(now)
    t = now + 4 * PERIOD  # the position late, the yaw fresh: coasting on the timing's yaw
    s(t / 1e9, t, fix, LINK_OK, timing=timing(t), taken=taken)
    assert asked == [False, True]
