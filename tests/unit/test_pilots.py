"""The typed interfaces (service/core/interfaces.py) and the controller registry.

Both pilots the control step drives define every member of the Pilot protocol themselves, with
the protocol's signature (an inherited stub would silently return None); every registered
controller has what the TrackingPilot uses of it; the schema's controller kinds are the registry's.
"""

from __future__ import annotations

import inspect
import math
import typing
from types import SimpleNamespace

import numpy as np
import pytest

from auvftc import config as config_mod
from auvftc.schema import Config, ControllerConfig
from auvftc.service.calibration.manoeuvres import ManoeuvrePilot
from auvftc.service.calibration.plan import build_plan
from auvftc.service.core.interfaces import Controller, Pilot
from auvftc.service.core.tracking import CONTROLLERS, KINDS, TrackingPilot, make_controller

MEMBERS = [n for n, v in vars(Pilot).items() if callable(v) or isinstance(v, property)]
MEMBERS = [n for n in MEMBERS if not n.startswith("_")]
ATTRIBUTES = list(Pilot.__annotations__)


def _pilots() -> list[Pilot]:
    cfg = Config()
    return [TrackingPilot(cfg), TrackingPilot(cfg, stick=True), ManoeuvrePilot(cfg, build_plan(cfg.calibrate))]


def test_the_protocol_has_the_members_the_step_and_the_service_use():
    assert set(MEMBERS) == {"started", "tick", "relocate", "late_fix", "set_setpoint_delay", "delay_stats",
                            "current_stats", "reference_path"}
    assert set(ATTRIBUTES) == {"offset", "velocity_ticks", "holds_heading"}


@pytest.mark.parametrize("cls", [TrackingPilot, ManoeuvrePilot])
@pytest.mark.parametrize("name", MEMBERS)
def test_each_pilot_defines_every_member_with_the_protocols_signature(cls, name):
    assert Pilot in cls.__mro__  # subclassed explicitly
    mine, theirs = inspect.getattr_static(cls, name), vars(Pilot)[name]
    assert mine is not theirs, f"{cls.__name__}.{name} is the protocol's stub"
    if isinstance(theirs, property):
        assert isinstance(mine, property)
        return
    got, want = inspect.signature(mine).parameters, inspect.signature(theirs).parameters
    assert [(p.name, p.kind, p.default) for p in got.values()] == [(p.name, p.kind, p.default) for p in want.values()]


@pytest.mark.parametrize("pilot", _pilots(), ids=lambda p: type(p).__name__)
def test_each_pilot_has_the_attributes_and_ticks_a_hold(pilot):
    assert isinstance(pilot, Pilot)
    assert pilot.offset.shape == (3,) and dict(pilot.velocity_ticks) == {}
    assert not pilot.started
    out = pilot.tick(0.0, np.zeros(3))
    assert pilot.started and out.finite and out.t == 0.0
    out = pilot.tick(0.02, np.zeros(3), hold=True, coast=False, coast_yaw=False, measured=True, taken=None,
                     velocity=None)
    assert out.hold and np.all(out.tau == 0)
    out = pilot.tick(0.04, (0.0, 0.0, 0.5), hold=True, measured=False, heading=True)  # the position lost, the yaw not
    assert out.hold and np.all(out.tau[:2] == 0) and bool(out.tau[2]) == pilot.holds_heading  # calibrate: neutral
    pilot.set_setpoint_delay(0.01)  # every pilot takes them, whether it uses them or not
    pilot.late_fix(0.0, (0.0, 0.0))
    assert pilot.delay_stats() is None or set(pilot.delay_stats()) == {"lead_ms", "replays", "ticks_replayed",
                                                                       "too_old"}


@pytest.mark.parametrize("kind", KINDS)
def test_every_registered_controller_has_what_the_tracking_pilot_uses(kind):
    c = make_controller(Config(), kind)
    assert isinstance(c, Controller) and c.name == kind
    assert isinstance(c.adapt, bool) and c.xi1.shape == (3,) and c.xi2.shape == (3,)
    assert c.xi1 is not c.xi1  # each read its own array (the tick's record keeps it)


def test_the_schemas_controller_kinds_are_the_registrys():
    kinds = typing.get_args(typing.get_type_hints(ControllerConfig)["kind"])
    assert kinds == KINDS == tuple(CONTROLLERS)
    assert ControllerConfig().kind == KINDS[0]


@pytest.mark.parametrize("kind", KINDS)
def test_the_pilot_and_its_controller_run_on_their_sections_alone(kind):
    """A controller reads only controller, observer, model, actuation, failsafe and link
    (interfaces.LawSections); the tracking pilot those and trajectory (PilotSections): built from those sections
    alone (nothing else of the Config to reach), each flies as it does from the whole Config."""
    cfg = config_mod.load(config_mod.resolve_path("vehicle_realistic"))
    law = SimpleNamespace(dof=cfg.dof, controller=cfg.controller, observer=cfg.observer, model=cfg.model,
                          actuation=cfg.actuation, failsafe=cfg.failsafe, link=cfg.link)
    sections = SimpleNamespace(**vars(law), trajectory=cfg.trajectory)
    assert make_controller(law, kind).name == kind
    a, b = TrackingPilot(cfg, kind, stick=True), TrackingPilot(sections, kind, stick=True)
    for k in range(50):
        eta = (0.1 * math.sin(0.1 * k), 0.02 * k, 0.01 * k)
        oa, ob = a.tick(k * 0.02, eta, hold=10 <= k < 20), b.tick(k * 0.02, eta, hold=10 <= k < 20)
        assert oa.stick.tolist() == ob.stick.tolist() and oa.tau.tolist() == ob.tau.tolist()
