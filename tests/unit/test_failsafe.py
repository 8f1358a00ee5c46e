"""Failsafe state machine: transitions, neutral/hold, stop actions, latching."""

from __future__ import annotations

from auvftc.config import replace
from auvftc.schema import Config
from auvftc.service.failsafe import HOLD, STOPPED, TRACKING, WAITING, Failsafe, Inputs

S = 1_000_000_000


def fs(**changes) -> Failsafe:
    return Failsafe(replace(Config(), **changes))


def ok(t: float, **kw) -> Inputs:
    base = dict(t_ns=round(t * S), pose_age_s=0.01, heartbeat_age_s=0.5, armed=True, manual=True)
    return Inputs(**{**base, **kw})


def test_waits_until_everything_is_clear():
    f = fs()
    d = f.update(ok(0, pose_age_s=None))
    assert (d.state, d.track, d.send, d.transition) == (WAITING, False, True, None)
    assert d.reasons == ("pose_missing",)
    d = f.update(ok(0.1, armed=False, manual=False))
    assert d.reasons == ("disarmed", "not_manual") and d.state == WAITING
    d = f.update(ok(0.2))
    assert d.state == TRACKING and d.track
    assert (d.transition.from_state, d.transition.to_state, d.transition.reason) == (WAITING, TRACKING, "clear")


def test_stale_pose_holds_and_fresh_pose_resumes():
    f = fs()
    f.update(ok(0))
    d = f.update(ok(1, pose_age_s=0.6))
    assert (d.state, d.track, d.send) == (HOLD, False, True)
    assert d.transition.reason == "pose_stale"
    assert f.update(ok(1.5, pose_age_s=0.7)).transition is None
    d = f.update(ok(2))
    assert d.state == TRACKING and d.transition.from_state == HOLD
    assert [t.to_state for t in f.transitions] == [TRACKING, HOLD, TRACKING]


def test_heartbeat_loss_and_operator_stop_hold():
    f = fs()
    f.update(ok(0))
    assert f.update(ok(1, heartbeat_age_s=3.5)).transition.reason == "heartbeat_lost"
    assert f.update(ok(2, heartbeat_age_s=None)).state == HOLD
    assert f.update(ok(3)).state == TRACKING
    d = f.update(ok(4, operator_stop=True, pose_age_s=0.9))
    assert d.state == HOLD and d.transition.reason == "pose_stale,operator_stop"


def test_stop_action_stop_is_latched_until_reset():
    f = fs(**{"failsafe.stop_action": "stop", "failsafe.stop_timeout_s": 5.0})
    f.update(ok(0))
    f.update(ok(1, pose_age_s=None))
    assert f.update(ok(5.9, pose_age_s=None)).state == HOLD
    d = f.update(ok(6.0, pose_age_s=None))
    assert (d.state, d.send, d.disarm) == (STOPPED, False, False)
    assert f.update(ok(7)).state == STOPPED  # pose back: still stopped
    f.reset()
    assert f.state == WAITING
    assert f.update(ok(8)).state == TRACKING


def test_stop_action_disarm_sends_one_disarm():
    f = fs(**{"failsafe.stop_action": "disarm", "failsafe.stop_timeout_s": 2.0})
    f.update(ok(0))
    f.update(ok(1, heartbeat_age_s=None))
    d = f.update(ok(3, heartbeat_age_s=None))
    assert d.state == STOPPED and d.disarm and d.send
    assert not f.update(ok(3.02, heartbeat_age_s=None)).disarm


def test_stop_action_neutral_resumes_when_clear():
    f = fs(**{"failsafe.stop_action": "neutral", "failsafe.stop_timeout_s": 2.0})
    f.update(ok(0))
    f.update(ok(1, pose_age_s=5))
    assert f.update(ok(3, pose_age_s=5)).state == STOPPED
    assert f.update(ok(4)).state == TRACKING


def test_non_finite_holds_for_one_pose_timeout():
    f = fs()
    f.update(ok(0))
    f.report_non_finite(round(0.02 * S))
    d = f.update(ok(0.04))
    assert d.state == HOLD and d.reasons == ("non_finite",)
    assert f.update(ok(0.5)).state == HOLD
    assert f.update(ok(0.6)).state == TRACKING


def test_armed_manual_requirement_can_be_off():
    f = fs(**{"failsafe.require_armed_manual": False})
    assert f.update(ok(0, armed=False, manual=False)).state == TRACKING


def test_a_hold_for_the_position_alone_keeps_the_heading_while_the_yaw_is_fresh():
    """failsafe.hold_heading: pose_stale (depth_missing) alone with a fresh yaw keeps the heading;
    any other condition with it, or a stale yaw, is the neutral hold; tracking clears it."""
    f = fs(**{"failsafe.hold_heading": True})
    f.update(ok(0, yaw_ok=True))
    d = f.update(ok(1, pose_age_s=0.6, yaw_ok=True))
    assert (d.state, d.track, d.send, d.heading) == (HOLD, False, True, True)
    assert not f.update(ok(1.1, pose_age_s=0.7)).heading  # the yaw is late too: no heading to hold
    for other in ({"heartbeat_age_s": 3.5}, {"operator_stop": True}, {"manual": False}, {"armed": False}):
        d = f.update(ok(1.2, pose_age_s=0.7, yaw_ok=True, **other))
        assert d.state == HOLD and len(d.reasons) == 2 and not d.heading, other
    assert f.update(ok(1.3, pose_age_s=0.7, yaw_ok=True)).heading
    assert f.update(ok(1.4, pose_age_s=0.3, yaw_ok=True, depth_missing=True)).heading  # dof 4: a pose without depth
    d = f.update(ok(2, yaw_ok=True))
    assert d.state == TRACKING and not d.heading


def test_the_heading_is_not_held_by_default_nor_waiting_stopped_or_too_deep():
    f = fs()
    f.update(ok(0, yaw_ok=True))
    assert f.update(ok(1, pose_age_s=0.6, yaw_ok=True)).state == HOLD
    assert not f.update(ok(1.1, pose_age_s=0.7, yaw_ok=True)).heading  # the schema's default: neutral
    f = fs(**{"failsafe.hold_heading": True, "failsafe.stop_timeout_s": 5.0, "failsafe.stop_action": "neutral",
              "failsafe.max_depth_m": 10.0})
    assert not f.update(ok(0, pose_age_s=None, yaw_ok=True)).heading  # waiting
    f.update(ok(0.1, yaw_ok=True))
    d = f.update(ok(1, pose_age_s=0.6, yaw_ok=True, depth_m=12.0))
    assert d.ascend and not d.heading  # too deep: the ascent, not a heading hold
    assert f.update(ok(1.1, pose_age_s=0.7, yaw_ok=True)).heading
    d = f.update(ok(6.0, pose_age_s=5.6, yaw_ok=True))
    assert d.state == STOPPED and not d.heading
