"""The fault matrix's cases (``auvftc faults``): link impairments, events injected on the wall
clock and faults scheduled in the plant's sensor streams, each with what the service must do;
the phases' timing; the base config every case starts from."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from auvftc import config as config_mod

# A realistic vehicle under the service's own failsafe: gentle gains, saturation, noise.
BASE = "vehicle_realistic.yaml"
BASE_OVERRIDES: dict[str, Any] = {
    "link": {"heartbeat_wait_s": 10, "param_check_timeout_s": 0.2, "arm_on_start": True,
             "set_manual_on_start": True},
    "failsafe": {"pose_timeout_s": 0.5, "stop_timeout_s": 30, "stop_action": "neutral",
                 "conflict_action": "report"},
    "sim": {"bind": "127.0.0.1", "port": 0, "mode": "realtime", "pilot_timeout_s": 3.0},
}


# ---------------------------------------------------------------------- config files
def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Deep merge of two mappings (b wins)."""
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(a[k], v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
    return out


def write_yaml(path: Path, base: str | Path = BASE, *overrides: dict[str, Any]) -> Path:
    """``base`` (a file in config/ or a path) deep-merged with ``overrides`` -> ``path``."""
    src = Path(base) if Path(base).is_absolute() else config_mod.resolve_path(str(base))
    data = yaml.safe_load(src.read_text()) or {}
    for o in overrides:
        data = merge(data, o)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass(frozen=True)
class Case:
    """One fault. ``impair`` applies to both directions for the whole run; ``action`` is an
    event injected after the pre-fault phase for ``fault_s`` seconds."""

    name: str
    description: str
    impair: dict[str, float] = field(default_factory=dict)
    action: str | None = None  # None | "freeze" | "reboot" | "reboot_rearm"
    fault_s: float = 0.0
    expect_neutral: bool | None = False  # None: may go neutral (then it must recover)
    expect_recover: bool = True
    expect_band: bool = True  # False: the fault itself moves the vehicle (a rebooted plant restarts
    #                          at its initial state), the post-fault error is reported, not judged
    overrides: dict[str, Any] = field(default_factory=dict)  # config for this case (both processes)
    # scheduled sensor faults (sensors.faults items, start_s relative to the fault start): see
    # SENSOR_CASES; the true excursion they cause is judged against these (None: reported only)
    sensor: tuple[dict[str, Any], ...] = ()
    max_true_m: float | None = None
    max_true_deg: float | None = None
    band_x: float = 2.0  # the normal band: max(band_x x nominal, nominal + 0.05 m)
    nominal: str = "nominal"  # the case whose steady error is this one's nominal


# the service's side of 1 Hz fixes (config/scenarios/acoustic_hold.yaml's): the stream requested at its rate,
# a pose timeout above the interval, the vehicle's acceleration between fixes allowed for by the gate
ACOUSTIC: dict[str, Any] = {"link": {"stream_rates": {"GLOBAL_POSITION_INT": 1}},
                            "failsafe": {"pose_timeout_s": 2.5, "max_accel_mps2": 1.0}}
CASES: tuple[Case, ...] = (
    Case("nominal", "no fault (the reference band)"),
    Case("loss5", "5 % packet loss, both directions", {"loss": 0.05}),
    Case("loss20", "20 % packet loss, both directions (3 heartbeats in a row lost, p = 0.8 % a second, "
                   "is a heartbeat_lost hold: allowed, must recover)", {"loss": 0.20}, expect_neutral=None),
    Case("loss50", "50 % packet loss, both directions; link.command_tries 20 (start-up commands get through "
                   "at 25 % per try, or the vehicle's HEARTBEAT showing MANUAL / armed confirms one whose ACK was "
                   "lost); heartbeat gaps > 3 s happen (the pose keeps the link alive until the last "
                   "HEARTBEAT is link.heartbeat_grace_s = 10 s old), so brief heartbeat_lost holds are allowed",
         {"loss": 0.50}, expect_neutral=None, overrides={"link": {"command_tries": 20}}),
    Case("delay50", "50 ms delay each way", {"delay_s": 0.05}),
    Case("delay200", "200 ms delay each way", {"delay_s": 0.20}),
    Case("jitter", "0-100 ms jitter each way", {"jitter_s": 0.10}),
    Case("acoustic1hz", "acoustic-like positioning without its latency, the reference of acoustic500: position "
                        "fixes at 1 Hz (the plant's sensors.gps.rate_hz; the service requests the 1 Hz stream, "
                        "failsafe.pose_timeout_s 2.5, max_accel_mps2 1.0 as config/scenarios/acoustic_hold.yaml); "
                        "its error is reported, not judged against the 10 Hz nominal",
         overrides={"sensors": {"gps": {"rate_hz": 1}}, **ACOUSTIC}, expect_band=False),
    Case("acoustic500", "acoustic1hz with each fix 0.5 s old when sent (sensors.gps.latency_s; the service told: "
                        "observer.position_latency_s 0.5); band 3 x acoustic1hz",
         overrides={"sensors": {"gps": {"rate_hz": 1, "latency_s": 0.5}}, "observer": {"position_latency_s": 0.5},
                    **ACOUSTIC}, band_x=3.0, nominal="acoustic1hz"),
    Case("duplicate", "20 % duplicated datagrams", {"duplicate": 0.20}),
    Case("reorder", "20 % reordered datagrams", {"reorder": 0.20}),
    Case("freeze0.5", "vehicle/link silent 0.5 s (plant SIGSTOP; = the pose timeout, so a hold of a tick "
                      "or two is allowed, must recover)", action="freeze", fault_s=0.5, expect_neutral=None),
    Case("freeze2", "vehicle/link silent 2 s (pose and heartbeat lost)", action="freeze", fault_s=2.0,
         expect_neutral=True),
    Case("freeze10", "vehicle/link silent 10 s", action="freeze", fault_s=10.0, expect_neutral=True),
    Case("reboot", "vehicle reboot: plant killed, restarted on the same port after 2 s (comes back "
                   "disarmed)", action="reboot", fault_s=2.0, expect_neutral=True, expect_recover=False,
         expect_band=False),
    Case("reboot_rearm", "vehicle reboot, then an operator arms it in MANUAL again (the plant restarts at "
                         "its initial state: a 2 m jump)", action="reboot_rearm", fault_s=2.0,
         expect_neutral=True, expect_band=False),
)
# ---------------------------------------------------------------------- scheduled sensor faults
# Faults inside the pose stream, scheduled in the plant (sensors.faults) at SENSOR_FAULT_AT_S +
# the pre phase on its clock (realtime: seconds since the plant started; the service is tracking
# by then). The service's NED origin is its first fix, as on a vehicle; the *true* excursion is
# the plant's truth moved into the service's frame (/origin) against the mission's reference less
# the relocations' shift (/relocation): the largest true position / heading error from the fault
# start to post_s after it, minus the largest of the pre window.
SENSOR_FAULT_AT_S = 8.0
def _sensor_case(name: str, description: str, *faults: dict[str, Any], **kw: Any) -> Case:
    return Case(name, description, action="sensor", fault_s=max(f["start_s"] + f["duration_s"] for f in faults),
                sensor=faults, **kw)


SENSOR_CASES: tuple[Case, ...] = (
    _sensor_case("pos_jump8", "position jump 8 m (north-east) for 5 s in every position message (a single bad "
                              "source; target: the vehicle moves < 0.5 m)",
                 {"kind": "jump", "stream": "position", "start_s": 0, "duration_s": 5, "north_m": 5.657,
                  "east_m": 5.657}, expect_neutral=None, max_true_m=0.5),
    _sensor_case("yaw_jump30", "yaw jump 30 deg for 5 s in ATTITUDE and GLOBAL_POSITION_INT.hdg (target: the "
                               "true heading moves < 10 deg)",
                 {"kind": "jump", "stream": "pose", "start_s": 0, "duration_s": 5, "yaw_deg": 30},
                 expect_neutral=None, max_true_deg=10.0),
    _sensor_case("nan_burst", "NaN in every pose field for 1 s (integer fields: invalid values); must never "
                              "reach the thrusters, may hold, must recover",
                 {"kind": "nan", "stream": "pose", "start_s": 0, "duration_s": 1}, expect_neutral=None),
    _sensor_case("pos_dropout2", "position messages (GLOBAL_POSITION_INT, GPS_RAW_INT, LOCAL_POSITION_NED) "
                                 "stop for 2 s, ATTITUDE and the heartbeat go on: the controller coasts on the "
                                 "observer in x, y (failsafe.coast_s) or holds (pose_stale), then tracks; "
                                 "target: the heading swings < 10 deg",
                 {"kind": "dropout", "stream": "position", "start_s": 0, "duration_s": 2}, expect_neutral=None,
                 max_true_deg=10.0),
    _sensor_case("yaw_dropout2", "ATTITUDE stops for 2 s, the position stream and heartbeat go on: the decoder "
                                 "takes GLOBAL_POSITION_INT.hdg, no neutral",
                 {"kind": "dropout", "stream": "yaw", "start_s": 0, "duration_s": 2}),
    _sensor_case("pos_frozen3", "position frozen (last values repeated, fresh time stamps) for 3 s: not "
                                "detectable from one message; the error after it is judged",
                 {"kind": "freeze", "stream": "position", "start_s": 0, "duration_s": 3}, expect_neutral=None),
    _sensor_case("time_step", "time_boot_ms of the position messages 5 s back for 3 s (then forward again) "
                              "while every stream goes on: two clock steps logged (the stamps re-based), never "
                              "a reboot; may hold, must recover",
                 {"kind": "time_step", "stream": "position", "start_s": 0, "duration_s": 3, "time_step_ms": -5000},
                 expect_neutral=None),
    _sensor_case("pos_reorder", "one position fix in two held up 0.25 s for 5 s, stamped when it was due: the "
                                "next ones overtake it (out of order, for the delay line, not a reject); target: "
                                "the vehicle moves < 0.5 m",
                 {"kind": "reorder", "stream": "position", "start_s": 0, "duration_s": 5, "latency_s": 0.25,
                  "every_n": 2}, max_true_m=0.5),
    _sensor_case("pos_latency", "position messages 0.4 s later for 5 s (a latency step; the receiver cannot "
                                "see it in time_boot_ms)",
                 {"kind": "latency", "stream": "position", "start_s": 0, "duration_s": 5, "latency_s": 0.4},
                 expect_neutral=None),
)
CASES = CASES + SENSOR_CASES


def sensor_schedule(case: Case, timing: Timing) -> dict[str, Any]:
    """The config overrides that schedule ``case``'s sensor faults on the plant's clock."""
    at = SENSOR_FAULT_AT_S + timing.pre_s
    return {"sensors": {"faults": [{**f, "start_s": f["start_s"] + at} for f in case.sensor]}}


QUICK = ("nominal", "loss20", "loss50", "delay200", "duplicate", "reorder", "freeze2", "reboot_rearm",
         "pos_jump8", "pos_dropout2")


@dataclass(frozen=True)
class Timing:
    pre_s: float
    post_s: float
    window_s: float  # steady error: the last window_s of pre and of post


QUICK_TIMING = Timing(pre_s=12.0, post_s=12.0, window_s=5.0)
FULL_TIMING = Timing(pre_s=30.0, post_s=30.0, window_s=15.0)
