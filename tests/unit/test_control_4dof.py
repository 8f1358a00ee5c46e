"""The 4-DOF control half (issue 27): the heave row of the law on the diving BlueROV2 plant, the depth
reference, the pose's depth and the depth failsafes."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config as config_mod
from auvftc.missions import offline
from auvftc.schema import Config, DepthProfileConfig
from auvftc.service.codes import Code
from auvftc.service.core.frames import ned_to_geodetic
from auvftc.service.core.tracking import TrackingPilot
from auvftc.service.core.trajectory import DepthProfile
from auvftc.service.failsafe import Failsafe
from auvftc.service.pose import PoseDecoder
from auvftc.service.step import LINK_OK, ControlStep, Fix


def scenario(name: str, **changes) -> Config:
    return config_mod.replace(config_mod.load(config_mod.resolve_path(f"scenarios/{name}.yaml")), **changes)


def test_the_depth_profile_dives_moves_between_levels_and_surfaces() -> None:
    p = DepthProfile(DepthProfileConfig(levels=((0.0, 1.0), (20.0, 3.0)), rate_mps=0.5, dive_rate_mps=0.25,
                                        surface_at_s=40.0), z0=0.2)
    assert p.sample(0.0) == (0.2, 0.25) and p.sample(3.2) == (1.0, 0.0)  # 0.8 m at 0.25 m/s
    assert p.sample(10.0) == (1.0, 0.0) and p.sample(22.0) == (2.0, 0.5) and p.sample(30.0) == (3.0, 0.0)
    assert p.sample(44.0) == (2.0, -0.25) and p.sample(100.0) == (0.0, 0.0)
    step = DepthProfile(DepthProfileConfig(levels=((0.0, 1.0), (30.0, 5.0)), rate_mps=0.0), z0=1.0)
    assert step.sample(29.99)[0] == 1.0 and step.sample(30.0) == (5.0, 0.0)
    assert DepthProfile(DepthProfileConfig(), z0=2.5).sample(50.0) == (2.5, 0.0)  # no level: the start depth


def test_depth_step_settles_within_15_s_with_at_most_a_decimetre_of_overshoot() -> None:
    """depth_step.yaml offline: 1 -> 5 m at once at 30 s (measured: 8.7 s to within 0.08 m, 1.1 cm over)."""
    res = offline.run(scenario("depth_step", **{"simulation.duration_s": 60.0}))
    z = res.eta_true[:, 3]
    after = res.t >= 30.0
    out = np.flatnonzero(after & (np.abs(z - 5.0) > 0.08))
    assert res.t[out[-1]] - 30.0 <= 15.0
    assert z[after].max() - 5.0 <= 0.1


@pytest.mark.parametrize("error_n", [3.0, -3.0])
def test_a_buoyancy_wrong_by_3_n_is_learnt_within_30_s(error_n: float) -> None:
    """helix_dive.yaml with the controller's buoyancy off by 3 N (the plant's is 0.63 N): the depth
    RMSE after 30 s stays within 0.03 m (measured: 0.0044 m either way; the earth-frame estimate's
    vertical component learns it, 2.99 N of the 3; without it the heave NN's bias: 0.0044-0.0045 m)."""
    cfg = scenario("helix_dive", **{"simulation.duration_s": 70.0})
    cfg = config_mod.replace(cfg, **{"model.buoyancy_n": cfg.model.buoyancy_n + error_n})
    res = offline.run(cfg)
    late = res.t >= 30.0
    assert float(np.sqrt(np.mean(res.e[late, 3] ** 2))) <= 0.03


@pytest.mark.parametrize("kind", ["dsc", "pid"])
def test_the_baselines_dive_too(kind: str) -> None:
    cfg = config_mod.replace(config_mod.load(config_mod.resolve_path("bluerov2")),
                             **{"simulation.duration_s": 40.0, "controller.kind": kind})
    res = offline.run(cfg)
    assert res.metrics["controller"] == kind and res.metrics["rmse_steady"]["z"] < 0.05
    assert abs(res.eta_true[-1, 3] - 2.0) < 0.05


def _step(cfg: Config) -> tuple[ControlStep, Failsafe]:
    fs = Failsafe(cfg)
    return ControlStep(cfg, TrackingPilot(cfg, stick=True), fs), fs


def test_a_pose_without_depth_holds_and_too_deep_ascends() -> None:
    cfg = config_mod.replace(config_mod.load(config_mod.resolve_path("bluerov2")), **{"failsafe.max_depth_m": 4.0})
    step, _ = _step(cfg)
    res = step(0.0, 0, Fix(0, 0.0, 0.0, 0.0, z=1.0), LINK_OK)
    assert res.decision.track and len(res.stick) == 4
    res = step(0.02, 20_000_000, Fix(20_000_000, 0.0, 0.0, 0.0), LINK_OK)  # no depth
    assert not res.decision.track and Code.DEPTH_MISSING in res.decision.reasons and tuple(res.stick) == (0, 0, 0)
    assert res.out is not None and res.out.hold and res.out.eta[3] == 1.0  # held on the last depth
    res = step(0.04, 40_000_000, Fix(40_000_000, 0.0, 0.0, 0.0, z=4.5), LINK_OK)
    assert Code.TOO_DEEP in res.decision.reasons and res.decision.ascend
    assert tuple(res.stick) == (0, 0, 0, 750)  # up at failsafe.ascend_stick 0.5, not neutral
    res = step(0.06, 60_000_000, Fix(60_000_000, 0.0, 0.0, 0.0, z=3.9), LINK_OK)
    assert res.decision.track and not res.decision.ascend


def test_three_dof_ignores_the_depth() -> None:
    step, _ = _step(Config())
    res = step(0.0, 0, Fix(0, 0.0, 0.0, 0.0, z=100.0), LINK_OK)
    assert res.decision.track and len(res.out.eta) == 3 and res.decision.reasons == ()


@pytest.mark.parametrize("source", ["local", "global"])
def test_the_decoder_reads_the_depth_of_the_position_message(source: str) -> None:
    cfg = config_mod.replace(config_mod.load(config_mod.resolve_path("bluerov2")),
                             **{"link.position_source": source, "link.origin_lat_deg": 47.0,
                                "link.origin_lon_deg": 8.0})
    dec = PoseDecoder(cfg)
    dec.on_message(mavlink.MAVLink_attitude_message(100, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0), 100_000_000)
    if source == "local":
        msg = mavlink.MAVLink_local_position_ned_message(110, 1.0, 2.0, 3.25, 0.0, 0.0, 0.0)
    else:
        lat, lon = ned_to_geodetic(1.0, 2.0, 47.0, 8.0)
        msg = mavlink.MAVLink_global_position_int_message(110, round(lat * 1e7), round(lon * 1e7), -3250, -3250,
                                                          0, 0, 0, 65535)
    pose = dec.on_message(msg, 110_000_000)
    assert pose is not None and pose.z == pytest.approx(3.25)
    three = PoseDecoder(config_mod.replace(cfg, dof=3))
    three.on_message(mavlink.MAVLink_attitude_message(100, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0), 100_000_000)
    assert three.on_message(msg, 110_000_000).z is None


def test_the_4dof_tick_records_the_heave_axis() -> None:
    cfg = config_mod.load(config_mod.resolve_path("bluerov2"))
    pilot = TrackingPilot(cfg, stick=True)
    out = pilot.tick(0.0, (0.0, 0.0, 0.0, 0.5))
    for v in (out.eta, out.eta_d, out.e, out.eta_hat, out.nu_hat, out.z1, out.z2, out.xi1, out.tau_cmd, out.tau,
              out.stick):
        assert len(v) == 4
    assert out.eta_d[3] == 0.5 and out.tau_cmd[3] > 0.0  # diving from 0.5 m to 2 m: Z down (NED +z)
    held = pilot.tick(0.02, (0.0, 0.0, 0.0, 0.5), hold=True)
    assert held.stick.tolist() == [0.0, 0.0, 0.0, 500.0]  # the neutral z stick is 500


def test_a_mission_deeper_than_the_depth_limit_is_a_config_error() -> None:
    text = config_mod.read_text(config_mod.resolve_path("scenarios/depth_step.yaml"))
    with pytest.raises(config_mod.ConfigError, match=r"trajectory\.depth\.levels.*failsafe\.max_depth_m \(4"):
        config_mod.loads(text.replace("  max_depth_m: 10 ", "  max_depth_m: 4 "), "depth_step.yaml")
