"""A control tick's record: :class:`TickOutput`, everything the tick did (the service's loop, the
recorder, the failsafe), and :class:`TickBrief`, the few fields the offline loop reads of it
(``TrackingPilot(record=False)``: ``auvftc simulate`` without a log, campaigns, tuning)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass
class TickOutput:
    """Everything one tick did, for the actuator, the failsafe and the recorder. (Not frozen: a
    frozen dataclass's __init__ sets its 26 fields through object.__setattr__, 4x the cost, and
    every tick makes one; nothing changes a tick's record once the pilot has returned it.)"""

    t: float
    eta: np.ndarray
    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    e: np.ndarray  # [x - x_d, y - y_d, wrap(psi - psi_d)] (dof 4: z - z_d appended; every vector has 4 entries)
    eta_hat: np.ndarray
    nu_hat: np.ndarray
    alpha1: np.ndarray
    x2c: np.ndarray
    x2c_dot: np.ndarray
    xi1: np.ndarray
    xi2: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    saturated: bool
    theta_norm: float
    hold: bool
    finite: bool
    controller: str
    stick: np.ndarray | None = None  # the MANUAL_CONTROL (x, y, r) that produces tau (stick mode)
    e_true: np.ndarray | None = None  # the vehicle's true tracking error, where the caller knows the truth
    velocity: str = "observer"  # the nu the law used: observer (nu_hat), vehicle (the report) or blend (not
    # recorded per tick: the loop logs its changes on /log, the run stats count the ticks)
    current: tuple[float, ...] | None = None  # the estimated current (north, east, uncertainty) [m/s]
    # (controller.current; None: off), dof 4 with its vertical component + (down [m/s], force, uncertainty [N])


class TickBrief(NamedTuple):
    """What the offline loop reads of a tick, with the values :class:`TickOutput` holds (its
    vectors as the float tuples they are made from): a tick without a log makes this instead, a
    fifth of the record's cost (no arrays, no theta norm, no record-only terms)."""

    t: float
    eta_d: np.ndarray
    tau_cmd: tuple[float, ...]
    tau: tuple[float, ...]  # (3-DOF a list)
    nu_hat: tuple[float, ...]
    saturated: bool
    hold: bool
    finite: bool
    stick: np.ndarray | None
    current: tuple[float, ...] | None
