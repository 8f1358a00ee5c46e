"""Fixed-step classical Runge-Kutta 4, the plant's integrator (sim_bridge/vehicle.py)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def rk4_step(fun: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One RK4 step of x_dot = fun(t, x) from t to t + h."""
    k1 = fun(t, x)
    k2 = fun(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = fun(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = fun(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
