"""The interfaces of what computes a tick, written once.

``Controller``: a control law with its observer, what :class:`tracking.TrackingPilot` drives (the
kinds of ``tracking.CONTROLLERS``: the paper's, DSC, PID). ``Pilot``: what the control step
(``service/step.py``) drives each period: the tracking :class:`tracking.TrackingPilot`, or
``auvftc calibrate``'s manoeuvre pilot (``service/calibration/manoeuvres.py``). Both pilots
subclass :class:`Pilot` and define every member themselves (a test checks it), so nothing
probes a pilot or a controller for what it has.

``LawSections`` and ``PilotSections``: the configuration sections a controller and the tracking
pilot read, and nothing else (the robust law sizes its dead zone and fix-rate share from
``failsafe``'s fix noise and ``link``'s stream rates); a ``schema.Config`` is both, and
tests/unit/test_pilots.py builds them from those sections alone.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # (the tracking pilot and the controllers import this module)
    from auvftc.schema import (
        ActuationConfig,
        ControllerConfig,
        FailsafeConfig,
        LinkConfig,
        ModelConfig,
        ObserverConfig,
        TrajectoryConfig,
    )
    from auvftc.service.core.controller import ControlTerms
    from auvftc.service.core.current import CurrentEstimator
    from auvftc.service.core.observer import NNObserver
    from auvftc.service.core.tracking import TickOutput
    from auvftc.service.core.trajectory import RefSample


class LawSections(Protocol):
    """What a control law reads of the configuration: its gains (``controller``, ``observer``),
    the nominal model (``model``) and the saturation and anti-windup (``actuation``); ``dof`` 3 or 4
    (4: the heave axis too)."""

    @property
    def dof(self) -> int: ...

    @property
    def controller(self) -> ControllerConfig: ...

    @property
    def observer(self) -> ObserverConfig: ...

    @property
    def model(self) -> ModelConfig: ...

    @property
    def actuation(self) -> ActuationConfig: ...

    @property
    def failsafe(self) -> FailsafeConfig: ...

    @property
    def link(self) -> LinkConfig: ...


class PilotSections(LawSections, Protocol):
    """What the tracking pilot reads besides its law's: the mission (``trajectory``) and of
    ``failsafe`` the rejoin after a hold (``rejoin_*``) and the speed bound (``max_speed_mps``)."""

    @property
    def trajectory(self) -> TrajectoryConfig: ...


@runtime_checkable
class Controller(Protocol):
    """A control law with its observer (6): one of ``tracking.CONTROLLERS``."""

    name: str
    observer: NNObserver
    adapt: bool  # the NN adaptation (32) is on (the TrackingPilot pauses it while coasting, rejoining)
    xi1: np.ndarray  # the compensation signals (19), (20); zeros for a law without them
    xi2: np.ndarray
    theta_norm: float  # ||theta_hat||, 0 without an NN
    current: CurrentEstimator | None  # the earth-frame current estimate (controller.current; None: off)
    drift: CurrentEstimator | None  # it, when the hold dead-reckons with it (controller.current.hold_drift)
    predict_drift: CurrentEstimator | None  # it, when the delay line predicts with it (predict_drift)
    heave: Any  # dof 4: the heave axis (heave.HeaveObserver: zh, wh, q1, q2), None in 3-DOF

    def start(self, eta: np.ndarray, ref: RefSample) -> None: ...

    def resume(self, eta: np.ndarray, ref: RefSample) -> None: ...

    def observe(self, dt: float, eta: np.ndarray | None) -> None: ...

    def compute(self, eta: np.ndarray, ref: RefSample) -> ControlTerms: ...

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None: ...


@runtime_checkable
class Pilot(Protocol):
    """What the control step drives (``service/step.py``); time [s] is the caller's."""

    offset: np.ndarray  # how far relocations moved the reference [x, y, psi] (zeros: none, or no reference)
    velocity_ticks: Counter[str]  # tracking ticks per velocity the law used (observer.velocity_source)
    holds_heading: bool  # a tick with ``heading`` sends the heading hold's yaw moment (False: every hold neutral)

    @property
    def started(self) -> bool:
        """The pilot has anchored on a pose (it ticks on through holds from then on)."""
        ...

    def tick(self, t: float, eta: Sequence[float], hold: bool = False, *, coast: bool = False,
             coast_yaw: bool = False, measured: bool = True, taken: tuple[float, float] | None = None,
             velocity: tuple[float, float, float] | None = None, heading: bool = False) -> TickOutput:
        """One control period at t with the measured eta = [x, y, psi] (dof 4: [x, y, psi, z]);
        ``hold`` neutral (``measured``: eta is a fix, else dead reckoning; ``heading``: a hold that
        may keep the heading, eta's yaw measured: failsafe.hold_heading); ``coast`` control on the
        prediction (``coast_yaw``: with eta's yaw); ``taken`` when the position and the yaw were
        taken; ``velocity`` the vehicle's report (vn, ve, r)."""
        ...

    def relocate(self, step: Any, shift: bool) -> None:
        """The pose gate accepted a relocation by ``step`` = [dx, dy, dpsi] (``shift``: the
        reference moves with it)."""
        ...

    def late_fix(self, taken: float, value: tuple[float, ...], yaw: bool = False) -> None:
        """An out-of-order sample taken at ``taken`` [s]: a position (x, y) or, ``yaw``, (psi,)."""
        ...

    def set_setpoint_delay(self, seconds: float) -> None:
        """The measured delay from a setpoint sent to its effect."""
        ...

    def delay_stats(self) -> dict[str, Any] | None:
        """What the delay line did (None: the pilot has none)."""
        ...

    def current_stats(self) -> dict[str, Any] | None:
        """What the current estimate did (None: the pilot has none)."""
        ...

    def reference_path(self, t: float, before_s: float, after_s: float, step_s: float) -> list[tuple[float, float]]:
        """The path the pilot follows around ``t``, (x, y) every ``step_s`` [s], for display
        (``/reference_path``); empty: none."""
        ...
