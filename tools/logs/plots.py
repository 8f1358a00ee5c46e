"""PNG figures of a run (matplotlib, Agg backend, imported on first use).

:func:`figures` builds them (name -> Figure), :func:`plot_run` writes them. Legends sit in the
figure's top margin, under the title, never over the data; the reference path is drawn as a
wide pale band under the vehicle's track, so both stay visible where they coincide; the error
plots say which error they show (the plant's true pose or the measured one, the scored one
first) and its RMSE. A 4-DOF run's pose, error, observer and effort figures have a 4th row: the
depth z, its error, w and the heave force Z.
"""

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
_HEAVE = {_AXES: ("z", "z (depth) [m]"), _BODY: ("w", "w [m/s]"), _WRENCH: ("Z", "Z [N]")}


def _rows(labels: tuple[tuple[str, str], ...], rs: RunSeries) -> tuple[tuple[str, str], ...]:
    """The figure's rows: ``labels``, and the heave one for a 4-DOF run."""
    return (*labels, _HEAVE[labels]) if rs.e.shape[1] == 4 else labels
REFERENCE = {"color": "0.6", "lw": 4.0, "alpha": 0.6, "solid_capstyle": "round", "zorder": 1}
LEGEND_TOP = 0.93  # the axes end here (figure fraction): the title and the legend row above
ERROR_LABEL = {"true": "true (the plant's pose)", "measured": "measured (the pose the controller saw)"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _legend(fig: Any, ax: Any) -> None:
    """The legend of ``ax`` in one row under the figure's title, outside every axes."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, LEGEND_TOP + 0.035),
                   ncol=len(handles), frameon=False, fontsize=9)


def layout(fig: Any) -> Any:
    """The final layout: axes below the title and the legend row."""
    fig.tight_layout(rect=(0, 0, 1, LEGEND_TOP if fig.legends else 1))
    return fig


def _save(fig: Any, path: Path) -> Path:
    layout(fig).savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def _three(plt: Any, title: str, labels: tuple[tuple[str, str], ...]) -> tuple[Any, Any]:
    fig, axes = plt.subplots(len(labels), 1, figsize=(9, 7 * len(labels) / 3), sharex=True)
    fig.suptitle(title)
    for ax, (_, label) in zip(axes, labels):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return fig, axes


def _errors(plt: Any, rs: RunSeries, t: np.ndarray, keep: np.ndarray, title: str) -> Any:
    """The tracking error over ``keep``: the scored one (true where the log has ground truth)
    and, when that is the true one, the measured one beside it; RMSE and max of the scored."""
    fig, axes = _three(plt, f"{title} ({ERROR_LABEL[rs.e_source].split(' (')[0]} error = pose - reference)",
                       _rows(_AXES, rs))
    for i, ax in enumerate(axes):
        e = rs.e[keep, i]
        if rs.e_true is not None:
            ax.plot(t[keep], rs.e_measured[keep, i], lw=0.7, color="0.55", label=ERROR_LABEL["measured"])
        ax.plot(t[keep], e, lw=1, color="C0", label=ERROR_LABEL[rs.e_source])
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_title(f"{rs.e_source} RMSE {rms(e, math.nan):.3g}, max |e| {np.nanmax(np.abs(e)):.3g}", fontsize=9,
                     loc="right")
    _legend(fig, axes[0])
    return fig


def _effort(plt: Any, rs: RunSeries, t: np.ndarray, keep: np.ndarray, title: str, limits: bool) -> Any:
    """Applied and commanded wrench (commanded dashed on top: visible where they coincide)."""
    fig, axes = _three(plt, title, _rows(_WRENCH, rs))
    for i, ax in enumerate(axes):
        ax.plot(t[keep], rs.tau[keep, i], lw=1.2, color="C1", label="applied")
        if rs.tau_cmd is not None:
            ax.plot(t[keep], rs.tau_cmd[keep, i], "--", lw=0.8, color="k", label="commanded")
        if limits and rs.limits is not None and np.isfinite(rs.limits[:, i]).any():
            lim = np.nanmax(rs.limits[:, i])
            ax.axhline(lim, color="r", ls=":", lw=1, label="limit")
            ax.axhline(-lim, color="r", ls=":", lw=1)
    _legend(fig, axes[0])
    return fig


def _xy(plt: Any, rs: RunSeries, title: str) -> Any:
    """The track over the reference path, with the vehicle's start and end marked."""
    fig, ax = plt.subplots(figsize=(7, 7.4))
    fig.suptitle(title)
    if rs.eta_d is not None:
        ax.plot(rs.eta_d[:, 1], rs.eta_d[:, 0], label="reference", **REFERENCE)
    ax.plot(rs.eta[:, 1], rs.eta[:, 0], lw=1.0, color="C0", zorder=2, label="vehicle (measured)")
    ok = np.flatnonzero(np.all(np.isfinite(rs.eta[:, :2]), axis=1))
    if len(ok):
        first, last = rs.eta[ok[0]], rs.eta[ok[-1]]
        ax.plot(first[1], first[0], "o", ms=8, mfc="none", mew=2, color="g", zorder=3, label="start")
        ax.plot(last[1], last[0], "s", ms=7, color="r", zorder=3, label="end")
    ax.set(xlabel="east y [m]", ylabel="north x [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    _legend(fig, ax)
    return fig


def figures(rs: RunSeries, title: str = "", steady_from_s: float | None = None) -> dict[str, Any]:
    """The run's figures by file name: xy, pose, errors, observer (with ground truth), tau and
    loop, and the steady window (``t >= steady_from_s`` from the first tick, default 20 s) on its
    own scale, errors_steady and tau_steady (when the run reaches it)."""
    plt = _pyplot()
    t = rs.t - rs.t[0]
    every = np.ones(len(t), dtype=bool)
    steady_from = STEADY_FROM_S if steady_from_s is None else steady_from_s
    steady = t >= steady_from
    prefix = f"{title}: " if title else ""
    out: dict[str, Any] = {}
    if rs.eta is not None:
        out["xy.png"] = _xy(plt, rs, f"{prefix}trajectory (NED)")
        fig, axes = _three(plt, f"{prefix}pose vs reference", _rows(_AXES, rs))
        for i, ax in enumerate(axes):
            meas = rs.eta[:, i]
            if i == 2:  # wrapped measurement next to the unwrapped reference: unwrap, align
                meas = np.unwrap(meas)
                if rs.eta_d is not None and np.isfinite(rs.eta_d[0, 2]):
                    meas = meas + 2 * np.pi * np.round((rs.eta_d[0, 2] - meas[0]) / (2 * np.pi))
            if rs.eta_d is not None:
                ax.plot(t, rs.eta_d[:, i], label="reference", **REFERENCE)
            ax.plot(t, meas, lw=1, color="C0", zorder=2, label="measured")
        _legend(fig, axes[0])
        out["pose.png"] = fig
    out["errors.png"] = _errors(plt, rs, t, every, f"{prefix}tracking error, whole run")
    if steady.sum() >= 2:
        out["errors_steady.png"] = _errors(plt, rs, t, steady,
                                           f"{prefix}tracking error, t >= {steady_from:g} s")
        if rs.tau is not None:
            out["tau_steady.png"] = _effort(plt, rs, t, steady,
                                            f"{prefix}control effort, steady window (t >= {steady_from:g} s)",
                                            limits=False)
    if rs.nu_hat is not None:
        fig, axes = _three(plt, f"{prefix}observer velocity", _rows(_BODY, rs))
        for i, ax in enumerate(axes):
            if rs.nu_true is not None:
                ax.plot(t, rs.nu_true[:, i], label="truth", **REFERENCE)
            ax.plot(t, rs.nu_hat[:, i], lw=1, color="C0", zorder=2, label="estimate")
        _legend(fig, axes[0])
        out["observer.png"] = fig
    if rs.tau is not None:
        out["tau.png"] = _effort(plt, rs, t, every, f"{prefix}control effort", limits=True)
    if len(rs.loop.get("log_time_ns", ())):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        a1.hist(rs.loop["lateness_ms"], bins=50)
        a1.set(xlabel="lateness [ms]", ylabel="ticks", title=f"{prefix}tick lateness")
        a2.hist(rs.loop["compute_us"], bins=50)
        a2.set(xlabel="compute [us]", title="tick compute time")
        out["loop.png"] = fig
    return out


def plot_run(rs: RunSeries, out_dir: str | Path, title: str = "",
             steady_from_s: float | None = None) -> list[Path]:
    """Write :func:`figures` as PNGs to ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [_save(fig, out / name) for name, fig in figures(rs, title, steady_from_s).items()]


def plot_compare_xy(runs: list[tuple[str, RunSeries]], out_path: str | Path) -> Path:
    """Overlay the XY trajectories of several runs (and the first run's reference)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 7.4))
    fig.suptitle("trajectories (NED)")
    ref = next((rs.eta_d for _, rs in runs if rs.eta_d is not None), None)
    if ref is not None:
        ax.plot(ref[:, 1], ref[:, 0], label="reference", **REFERENCE)
    for label, rs in runs:
        if rs.eta is not None:
            ax.plot(rs.eta[:, 1], rs.eta[:, 0], lw=1.2, zorder=2, label=label)
    ax.set(xlabel="east y [m]", ylabel="north x [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    _legend(fig, ax)
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, Path(out_path))
