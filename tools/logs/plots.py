"""PNG figures of a run (matplotlib, Agg backend, imported on first use)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from auvftc.tools.logs.runseries import RunSeries
from auvftc.tools.metrics import STEADY_FROM_S, rms

_AXES = (("x", "x [m]"), ("y", "y [m]"), ("psi", "psi [rad]"))
_BODY = (("u", "u [m/s]"), ("v", "v [m/s]"), ("r", "r [rad/s]"))
_WRENCH = (("X", "X [N]"), ("Y", "Y [N]"), ("N", "N [N m]"))


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def _three(plt: Any, title: str, labels: tuple[tuple[str, str], ...]) -> tuple[Any, Any]:
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    fig.suptitle(title)
    for ax, (_, label) in zip(axes, labels):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return fig, axes


def _steady(plt: Any, rs: RunSeries, t: np.ndarray, steady_from_s: float, prefix: str, out: Path) -> list[Path]:
    """errors_steady.png and tau_steady.png: the window ``t >= steady_from_s`` on its own scale
    (over the whole run the start-up transient sets the scale and hides the steady error)."""
    keep = t >= steady_from_s
    if keep.sum() < 2:
        return []
    ts = t[keep]
    written = []
    fig, axes = _three(plt, f"{prefix}tracking error, steady window (t >= {steady_from_s:g} s)", _AXES)
    for i, ax in enumerate(axes):
        e = rs.e[keep, i]
        ax.plot(ts, e, lw=1)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_title(f"RMSE {rms(e, math.nan):.3g}, max |e| {np.nanmax(np.abs(e)):.3g}", fontsize=9, loc="right")
    written.append(_save(fig, out / "errors_steady.png"))
    if rs.tau is not None:
        fig, axes = _three(plt, f"{prefix}control effort, steady window (t >= {steady_from_s:g} s)", _WRENCH)
        for i, ax in enumerate(axes):
            if rs.tau_cmd is not None:
                ax.plot(ts, rs.tau_cmd[keep, i], lw=0.8, alpha=0.6, label="commanded")
            ax.plot(ts, rs.tau[keep, i], lw=1, label="applied")
        axes[0].legend()
        written.append(_save(fig, out / "tau_steady.png"))
    return written


def plot_run(rs: RunSeries, out_dir: str | Path, title: str = "",
             steady_from_s: float | None = None) -> list[Path]:
    """Write xy, pose, errors, observer (with ground truth), tau and loop PNGs to ``out_dir``,
    and the steady window (``t >= steady_from_s`` from the first tick, default 20 s) on its own
    scale: errors_steady and tau_steady (when the run reaches it)."""
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = rs.t - rs.t[0]
    written = []
    prefix = f"{title}: " if title else ""
    if rs.eta is not None:
        fig, ax = plt.subplots(figsize=(7, 7))
        if rs.eta_d is not None:
            ax.plot(rs.eta_d[:, 1], rs.eta_d[:, 0], "k--", lw=1, label="reference")
        ax.plot(rs.eta[:, 1], rs.eta[:, 0], lw=1.2, label="vehicle")
        ax.set(xlabel="east y [m]", ylabel="north x [m]", title=f"{prefix}trajectory (NED)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend()
        written.append(_save(fig, out / "xy.png"))
        fig, axes = _three(plt, f"{prefix}pose vs reference", _AXES)
        for i, ax in enumerate(axes):
            meas = rs.eta[:, i]
            if i == 2:  # wrapped measurement next to the unwrapped reference: unwrap, align
                meas = np.unwrap(meas)
                if rs.eta_d is not None and np.isfinite(rs.eta_d[0, 2]):
                    meas = meas + 2 * np.pi * np.round((rs.eta_d[0, 2] - meas[0]) / (2 * np.pi))
            ax.plot(t, meas, lw=1, label="measured")
            if rs.eta_d is not None:
                ax.plot(t, rs.eta_d[:, i], "k--", lw=1, label="reference")
        axes[0].legend()
        written.append(_save(fig, out / "pose.png"))
    fig, axes = _three(plt, f"{prefix}tracking error, whole run", _AXES)
    for i, ax in enumerate(axes):
        ax.plot(t, rs.e[:, i], lw=1)
    written.append(_save(fig, out / "errors.png"))
    written += _steady(plt, rs, t, STEADY_FROM_S if steady_from_s is None else steady_from_s, prefix, out)
    if rs.nu_hat is not None:
        fig, axes = _three(plt, f"{prefix}observer velocity", _BODY)
        for i, ax in enumerate(axes):
            ax.plot(t, rs.nu_hat[:, i], lw=1, label="estimate")
            if rs.nu_true is not None:
                ax.plot(t, rs.nu_true[:, i], "k--", lw=1, label="truth")
        axes[0].legend()
        written.append(_save(fig, out / "observer.png"))
    if rs.tau is not None:
        fig, axes = _three(plt, f"{prefix}control effort", _WRENCH)
        for i, ax in enumerate(axes):
            if rs.tau_cmd is not None:
                ax.plot(t, rs.tau_cmd[:, i], lw=0.8, alpha=0.6, label="commanded")
            ax.plot(t, rs.tau[:, i], lw=1, label="applied")
            if rs.limits is not None and np.isfinite(rs.limits[:, i]).any():
                lim = np.nanmax(rs.limits[:, i])
                ax.axhline(lim, color="r", ls=":", lw=1, label="limit")
                ax.axhline(-lim, color="r", ls=":", lw=1)
        axes[0].legend()
        written.append(_save(fig, out / "tau.png"))
    if len(rs.loop.get("log_time_ns", ())):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        a1.hist(rs.loop["lateness_ms"], bins=50)
        a1.set(xlabel="lateness [ms]", ylabel="ticks", title=f"{prefix}tick lateness")
        a2.hist(rs.loop["compute_us"], bins=50)
        a2.set(xlabel="compute [us]", title="tick compute time")
        written.append(_save(fig, out / "loop.png"))
    return written


def plot_compare_xy(runs: list[tuple[str, RunSeries]], out_path: str | Path) -> Path:
    """Overlay the XY trajectories of several runs (and the first run's reference)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 7))
    ref = next((rs.eta_d for _, rs in runs if rs.eta_d is not None), None)
    if ref is not None:
        ax.plot(ref[:, 1], ref[:, 0], "k--", lw=1, label="reference")
    for label, rs in runs:
        if rs.eta is not None:
            ax.plot(rs.eta[:, 1], rs.eta[:, 0], lw=1.2, label=label)
    ax.set(xlabel="east y [m]", ylabel="north x [m]", title="trajectories (NED)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend()
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, Path(out_path))
