"""Delay compensation (service/core/delay.py): late pose samples and a setpoint delay, offline
(``simulate`` with sensor latencies and ``simulation.setpoint_delay_s``) and in the loop's
conversion of the vehicle's stamps."""

from __future__ import annotations

import math

import numpy as np

from auvftc.config import load, replace
from auvftc.missions import offline
from auvftc.schema import Config
from auvftc.service.clock import ManualClock
from auvftc.service.core.delay import PoseDelayLine
from auvftc.service.core.tracking import TrackingPilot
from auvftc.service.failsafe import Failsafe
from auvftc.service.loop import ControlLoop, VehicleStatus
from auvftc.service.messages import PoseSample

DT = 0.02


def steady_position_rmse(cfg: Config) -> float:
    r = offline.run(cfg).metrics["rmse_steady"]
    return math.hypot(r["x"], r["y"])


def realistic(**changes) -> Config:
    return replace(load("config/vehicle_realistic.yaml"),
                   **{"simulation.duration_s": 40.0, "simulation.steady_from_s": 20.0, **changes})


def test_fresh_samples_leave_the_closed_loop_exactly_as_without_compensation() -> None:
    """10 Hz GPS and 20 Hz compass at 50 Hz control, no latency: the same run to the last bit."""
    on = offline.run(realistic(**{"simulation.duration_s": 15.0}))
    off = offline.run(realistic(**{"simulation.duration_s": 15.0, "observer.delay_compensation": False}))
    assert np.array_equal(on.e, off.e) and np.array_equal(on.tau, off.tau)


def test_a_known_pose_latency_is_compensated() -> None:
    """Position and yaw 0.2 s old: without compensation the loop oscillates far off the circle."""
    late = {"sensors.gps.latency_s": 0.2, "sensors.compass.latency_s": 0.2}
    known = {"observer.position_latency_s": 0.2, "observer.yaw_latency_s": 0.2}
    nominal = steady_position_rmse(realistic())
    told = steady_position_rmse(realistic(**late, **known))
    untold = steady_position_rmse(realistic(**late))  # the latency not configured: samples taken as fresh
    assert told < 2.5 * nominal, (told, nominal)
    assert untold > 3 * told, (untold, told)


def test_a_setpoint_delay_is_compensated_by_the_lead() -> None:
    """0.2 s from setpoint to effect (no noise, no current: what the model can predict): without
    the lead the loop swings 0.45 m off the circle, with it the error stays near nominal."""
    calm = {"sensors.gps.noise_std_m": 0.0, "sensors.compass.noise_std_deg": 0.0, "disturbance.current_ned": (0.0, 0.0)}
    nominal = steady_position_rmse(realistic(**calm))
    delay = {"simulation.setpoint_delay_s": 0.2}
    lead = steady_position_rmse(realistic(**calm, **delay, **{"observer.setpoint_delay_s": 0.2}))
    no_lead = steady_position_rmse(realistic(**calm, **delay))
    assert lead < 3 * nominal, (lead, nominal)
    assert no_lead > 10 * lead, (no_lead, lead)


# ---------------------------------------------------------------------- the delay line alone
K = 3.0


def toy_predict(h, state, meas, tau):
    """A kinematic observer per axis: eta_hat' = nu_hat + K et, nu_hat' = tau + K et (no d_hat)."""
    eh, nh, d = state
    et = [0.0 if m is None else m - e for m, e in zip(meas, eh)]
    return (tuple(e + h * (n + K * x) for e, n, x in zip(eh, nh, et)),
            tuple(n + h * (u + K * x) for n, u, x in zip(nh, tau, et)), d)


def run_line(arrivals: dict[int, tuple[float, float]], ticks: int,
             late: dict[int, tuple[float, float]] | None = None, bias: float = 0.0) -> tuple[PoseDelayLine, list]:
    """Feed a PoseDelayLine one tick at a time: from tick k on the pose read is ``arrivals[k]``
    (taken, x), and ``late[k]`` (taken, x) arrives out of order before tick k; the controller's
    own step is the toy observer's on the pose the plan gives, with ``bias`` added to its x
    acceleration (a model of its own, as the NN's f_hat: the predictor does not have it)."""
    line = PoseDelayLine(DT, 2.0)
    eh, nh = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    current = (0.0, 0.0)
    states = []
    for k in range(ticks):
        current = arrivals.get(k, current)
        if late and k in late:
            line.late(late[k][0], (late[k][1], 0.0))
        plan = line.plan(k * DT, (current[1], 0.0, 0.0), (current[0], k * DT), True, True, eh, nh,
                         toy_predict)
        eh, nh, _ = toy_predict(DT, (plan.eh, plan.nh, None), tuple(plan.eta.tolist()), (bias, 0.0, 0.0))
        line.commit((0.0, 0.0, 0.0), toy_predict)
        states.append(eh)
    return line, states


def test_a_late_sample_corrects_the_estimate_at_its_own_time() -> None:
    """A vehicle at 0.5 m/s, 10 Hz fixes that arrive 10 ticks (0.2 s) late: the estimate of now
    converges as fast and as close as with fresh fixes (the replay), instead of lagging 0.1 m."""
    fresh = {k: (k * DT, 0.5 * k * DT) for k in range(0, 500, 5)}
    late = {k + 10: (k * DT, 0.5 * k * DT) for k in range(0, 500, 5)}
    _, s_fresh = run_line(fresh, 500)
    line, s_late = run_line(late, 500)
    truth = 0.5 * DT * np.arange(1, 501)
    err_fresh = np.abs(np.array(s_fresh)[300:, 0] - truth[300:]).max()
    err_late = np.abs(np.array(s_late)[300:, 0] - truth[300:]).max()
    assert err_late < 1.5 * err_fresh + 1e-3, (err_late, err_fresh)
    assert line.replays >= 95 and line.replayed >= 95 * 10  # one per fix (98 arrive), 10 ticks back


def test_out_of_order_samples_end_where_in_order_ones_do() -> None:
    """Two late fixes arriving in the wrong order give, once both are in, the estimate they give in
    order (the older one replays from its own tick; the newer one keeps the ticks it owns)."""
    in_order = {20: (0.10, 1.0), 21: (0.14, 1.1)}
    swapped = {20: (0.14, 1.1), 21: (0.10, 1.0)}
    _, a = run_line(in_order, 40)
    _, b = run_line(swapped, 40)
    assert a[20] != b[20] and a[21:] == b[21:]


def test_an_overtaken_fix_given_late_replays_from_its_own_tick() -> None:
    """The fix taken at 0.10 s is overtaken by the one of 0.14 s and arrives a tick after it, not as
    the pose read but as an out-of-order sample (``late``): from then on the estimate is the one the
    in-order arrival gives, and it was used (a replay), not dropped."""
    in_order = {20: (0.10, 1.0), 21: (0.14, 1.1)}
    _, a = run_line(in_order, 40)
    line, b = run_line({21: (0.14, 1.1)}, 40, late={22: (0.10, 1.0)})
    _, dropped = run_line({21: (0.14, 1.1)}, 40)
    assert b[22:] == a[22:] and dropped[22:] != a[22:]
    assert line.replays == 2 and line.too_old == 0


def test_a_late_fix_ends_where_it_ends_on_time_whatever_the_controller_s_own_model() -> None:
    """The controller's own observer has a model the predictor lacks (an acceleration of 0.5 m/s^2,
    as the NN's f_hat): a fix taken at 0.4 s that arrives 10 ticks late ends, once in, where it ends
    read a tick late, as on time (the ticks after its own keep their propagation and take only the
    fix's correction); replayed on the predictor alone those ticks would lose 0.5 m/s^2 x 0.2 s."""
    on_time = run_line({21: (0.40, 1.0)}, 40, bias=0.5)[1]
    line, late = run_line({31: (0.40, 1.0)}, 40, bias=0.5)
    unbiased = run_line({21: (0.40, 1.0)}, 40)[1]
    assert line.replays == 1 and late[30] != on_time[30]
    assert np.allclose(late[31:], on_time[31:], rtol=0.0, atol=1e-12)
    assert abs(on_time[31][0] - unbiased[31][0]) > 0.01  # the controller's own model matters here


def test_a_sample_older_than_the_history_is_counted_and_used_from_the_oldest_tick() -> None:
    """A fix 5 s old with 2 s of history, newer than any other: it corrects from the oldest tick kept."""
    line, states = run_line({0: (-10.0, 0.0), 150: (-5.0, 2.0)}, 160)
    assert line.too_old == 1 and states[149][0] == 0.0 and states[-1][0] > 0.5


# ---------------------------------------------------------------------- the loop's stamps
def test_the_loop_dates_samples_by_the_vehicle_clock_and_the_configured_latency() -> None:
    cfg = replace(Config(), **{"trajectory.kind": "hold", "observer.position_latency_s": 0.5})
    clock = ManualClock()
    loop = ControlLoop(cfg, clock, TrackingPilot(cfg), Failsafe(cfg), pose=lambda: None,
                       vehicle=VehicleStatus(), send=lambda m: None,
                       sample_time=lambda ms: ms * 1e6 - 3e9)  # the vehicle's clock is 3 s ahead of ours
    pose = PoseSample(t_ns=10_200_000_000, x=0.0, y=0.0, psi=0.0, boot_ms=13_000, yaw_boot_ms=13_150)
    taken = loop._taken(pose, (0.0, 10_180_000_000))
    assert taken[0] == 10.0 - 0.5  # taken at 10.0 s our time, less the configured 0.5 s
    # the yaw's stamp says 10.15 s, but it arrived at 10.18 s (<= the fix): the pose's reception bounds it
    assert math.isclose(taken[1], 10.15)
    future = PoseSample(t_ns=10_000_000_000, x=0.0, y=0.0, psi=0.0, boot_ms=13_500, yaw_boot_ms=None)
    assert loop._taken(future, None) == (10.0 - 0.5, 10.0)  # never after it arrived; no stamp: as received


def test_the_nominal_model_observer_carries_the_paper_controller_between_slow_fixes() -> None:
    """1 Hz position fixes (acoustic-like): the paper's observer (6) drifts between them, the
    nominal-model observer with its learnt disturbance (``observer.model: nominal``) does not,
    and a known 0.5 s latency on top costs it less than 3x. The current estimate, which both share, is
    off: it is not what this compares (with it, its observer's correction at the fix's instant took the
    paper observer's run from 0.715 to 0.641 m, the nominal one's stayed 0.325 m)."""
    slow = {"sensors.gps.rate_hz": 1.0, "simulation.duration_s": 80.0, "simulation.steady_from_s": 30.0,
            "controller.current.enabled": False}
    late = {"sensors.gps.latency_s": 0.5, "observer.position_latency_s": 0.5}
    paper = steady_position_rmse(realistic(**slow))
    nominal = steady_position_rmse(realistic(**slow, **{"observer.model": "nominal"}))
    nominal_late = steady_position_rmse(realistic(**slow, **late, **{"observer.model": "nominal"}))
    assert nominal < 0.5 * paper, (nominal, paper)
    assert nominal_late < 3 * nominal, (nominal_late, nominal)


def test_a_vehicle_clock_step_does_not_date_fixes_seconds_back() -> None:
    """The stamps jump 5 s back (a re-sync the clock estimate has not seen yet): the fix is dated
    by its stream's usual age, not 5 s old."""
    cfg = replace(Config(), **{"trajectory.kind": "hold"})
    loop = ControlLoop(cfg, ManualClock(), TrackingPilot(cfg), Failsafe(cfg), pose=lambda: None,
                       vehicle=VehicleStatus(), send=lambda m: None, sample_time=lambda ms: ms * 1e6)
    for k in range(10):  # fixes 0.1 s apart, each 50 ms old when it arrives
        recv = 1_000_000_000 + k * 100_000_000
        taken = loop._taken(PoseSample(t_ns=recv, x=0.0, y=0.0, psi=0.0, boot_ms=recv // 1_000_000 - 50,
                                       yaw_boot_ms=recv // 1_000_000 - 50), None)
        assert math.isclose(taken[0], recv / 1e9 - 0.05)
    recv += 100_000_000
    stepped = loop._taken(PoseSample(t_ns=recv, x=0.0, y=0.0, psi=0.0, boot_ms=recv // 1_000_000 - 5050,
                                     yaw_boot_ms=recv // 1_000_000 - 5050), None)
    assert math.isclose(stepped[0], recv / 1e9 - 0.05) and math.isclose(stepped[1], recv / 1e9 - 0.05)


def test_reordered_fixes_reach_the_delay_line_through_the_decoder_and_the_loop() -> None:
    """The plant holds up one position fix and one ATTITUDE in two by 0.25 s for 10 s (``reorder``
    on stream pose: the next ones overtake them), through the service's decoder and loop: each
    held-up sample is out of order (50 fixes, 100 yaws), none is rejected, they replay the observer
    from their own ticks, and the true error stays what it is without the fault (measured: RMS
    0.038 m against 0.039 m, the largest 0.091 m against 0.065 m)."""
    from pose_mission import fly, mission_config

    from auvftc.schema import SensorFault

    fault = SensorFault(kind="reorder", stream="pose", start_s=20.0, duration_s=10.0, latency_s=0.25, every_n=2)
    loops: list = []
    base = fly(mission_config(), 40.0, dated=True)
    res = fly(mission_config(**{"sensors.faults": (fault,)}), 40.0, dated=True, loop_out=loops)
    decoder, line = loops[0].gate, loops[0].pilot.delay
    assert decoder.out_of_order == 150 and res.rejects == base.rejects
    assert line.replays >= 50 and line.too_old == 0
    during = res.window(20.0, 35.0)
    rms = [float(np.sqrt(np.mean(r.pos_err()[during] ** 2))) for r in (res, base)]
    assert rms[0] < 1.1 * rms[1] and res.pos_err()[during].max() < 0.15, rms
