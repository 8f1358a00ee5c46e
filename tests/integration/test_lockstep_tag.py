"""Lockstep: a tagged setpoint answers one step; a late duplicate never takes a second step."""

from __future__ import annotations

from auvftc.contract import lockstep_tag


def test_a_stale_tagged_setpoint_is_dropped_and_counted(start_sim, clients) -> None:
    sim = start_sim("sim: {mode: lockstep, lockstep_resend_s: 5.0}")
    c = clients(sim.port)
    c.hello()
    c.arm_manual()
    c.wait("SYSTEM_TIME", cond=lambda m: m.time_boot_ms == 0)
    c.marker_ms = 0

    def tagged(ms: int) -> None:
        c.mav.manual_control_send(1, 100, 0, 500, 0, 0, aux6=lockstep_tag(ms))

    def next_marker() -> int:
        return c.wait("SYSTEM_TIME", cond=lambda m: m.time_boot_ms > c.marker_ms).time_boot_ms

    tagged(0)  # the answer to the t = 0 marker: one step
    c.marker_ms = next_marker()
    assert c.marker_ms == 20
    tagged(0)  # the same answer again (it crossed a re-sent marker): no step
    tagged(20)  # the answer to the current marker: one step
    c.marker_ms = next_marker()
    assert c.marker_ms == 40
    c.manual(100)  # untagged (a ground station): a step, as before
    assert next_marker() == 60
    stats = sim.stop()
    assert stats["lockstep_steps"] == 3 and stats["stale_setpoints"] == 1
