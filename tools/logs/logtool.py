"""``auvftc log info|summary|plot|export|tlog|compare|check|recover|yaw``: thin CLI over the log modules.

With ``--json`` each command prints one JSON object on stdout. Progress goes to stderr only
when stdout is a terminal. A file that is not a readable MCAP log ends the command with a
one-line reason (exit 2); ``check`` exits 1 when it finds problems.
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from auvftc import extras
from auvftc.errors import CommandError
from auvftc.tools import metrics
from auvftc.tools.logs import export, logread, logrepair, runseries, yaw_oscillation
from auvftc.tools.logs.logread import LogError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``log`` subcommands and their flags."""
    sub = parser.add_subparsers(dest="log_command", metavar="ACTION", required=True)

    def cmd(name: str, help_text: str, files: str = "FILE") -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        if files == "FILE":
            p.add_argument("file", metavar="FILE", help="MCAP log")
        else:
            p.add_argument("files", metavar="FILE", nargs="+", help="MCAP logs")
        # also accepted after the action; SUPPRESS keeps ``log --json ACTION`` working
        p.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                       help="print the result as one JSON object")
        return p

    cmd("info", "duration, channels, counts, rates, gaps, metadata")
    for p in (cmd("summary", "tracking metrics of a run (MSE/RMSE, steady window, observer, effort, loop)"),
              cmd("compare", "metrics of several runs side by side (Table 3 layout)", "+")):
        p.add_argument("--steady-from", type=float, default=None, metavar="S",
                       help="steady window start [s from the first tick] (default: the logged config's, else 20)")
    p = sub.choices["compare"]
    p.add_argument("--out", metavar="DIR", help="also write compare_xy.png here")
    p = cmd("plot", "PNG figures of a run (the whole run, and the steady window on its own scale)")
    p.add_argument("--out", metavar="DIR", required=True, help="directory for the PNGs")
    p.add_argument("--steady-from", type=float, default=None, metavar="S",
                   help="steady window start [s from the first tick] (default: the logged config's, else 20)")
    p = cmd("export", "one topic as CSV or NDJSON")
    p.add_argument("--topic", required=True, help="e.g. /tracking_error")
    p.add_argument("--format", choices=("csv", "ndjson"), default="csv")
    p.add_argument("--out", metavar="F", help="output file (default: stdout)")
    p = cmd("tlog", "raw MAVLink frames as a .tlog (pymavlink/MAVProxy readable)")
    p.add_argument("--out", metavar="F", required=True, help="output .tlog")
    p.add_argument("--direction", choices=("in", "out", "both"), default="both")
    cmd("check", "integrity: finished, readable, summary and counts")
    p = cmd("recover", "salvage an unfinished file into a finished one")
    p.add_argument("out", metavar="OUT", help="the new MCAP file")
    yaw_oscillation.add_arguments(cmd("yaw", "steady-window tracking and yaw-rate oscillation of a control run"))


def _progress() -> Any:
    if not sys.stdout.isatty():
        return None

    def show(fraction: float) -> None:
        print(f"\rreading {fraction:4.0%}", end="", file=sys.stderr, flush=True)

    return show


def _end_progress() -> None:
    if sys.stdout.isatty():
        print("\r", end="", file=sys.stderr)


def _scan(path: str, topics: set[str] | None = None) -> logread.Scan:
    s = logread.scan(path, topics=topics, progress=_progress())
    _end_progress()
    return s


def _emit(args: argparse.Namespace, obj: dict[str, Any], text: str) -> None:
    print(json.dumps(obj) if args.json else text)


def _fmt(v: Any, spec: str = ".4g") -> str:
    return "-" if v is None else format(v, spec)


def _utc(unix_ns: int | None) -> str | None:
    if unix_ns is None:
        return None
    return datetime.fromtimestamp(unix_ns / 1e9, timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"


def log_clock(s: logread.Scan) -> dict[str, Any]:
    """How this file's log time relates to Unix time and to the control clock.

    Current files: log time is Unix ns (``log_time: unix_ns``), = control clock +
    ``control_offset_ns``. Files of earlier versions logged the control clock itself, with
    ``unix_offset_ns`` (when known) to add for Unix time.
    """
    run = s.metadata.get("run", {})
    unix = s.unix_offset_ns()
    if run.get("log_time") == "unix_ns":
        ctrl = run.get("control_offset_ns", "")
        return {"log_time": "unix_ns", "control_clock": run.get("control_clock"),
                "control_offset_ns": int(ctrl) if ctrl else None, "unix_offset_ns": 0}
    return {"log_time": "control_clock", "control_clock": None, "control_offset_ns": 0,
            "unix_offset_ns": unix}


def _info(args: argparse.Namespace) -> int:
    s = _scan(args.file)
    d = logread.info(s)
    clock = log_clock(s)
    off = clock["unix_offset_ns"]
    d["clock"] = clock
    d["start_utc"] = None if off is None or d["start_ns"] is None else _utc(d["start_ns"] + off)
    when = (f"started {d['start_utc']}" if d["start_utc"] else "start date unknown (log time = control clock)")
    lines = [f"{d['file']}: {d['bytes'] / 1e3:.1f} kB, "
             f"{'finished' if d['finished'] else 'UNFINISHED: ' + str(d['truncated'])}",
             f"duration {d['duration_s']:.3f} s, {d['messages']} messages, {when}",
             f"{'topic':<18} {'schema':<24} {'count':>8} {'rate_hz':>8} {'max_gap_s':>9} gaps"]
    for c in d["channels"]:
        lines.append(f"{c['topic']:<18} {str(c['schema']):<24} {c['count']:>8} "
                     f"{_fmt(c['rate_hz'], '.2f'):>8} {_fmt(c['max_gap_s'], '.3f'):>9} {c['gaps']}")
    for name, meta in d["metadata"].items():
        lines.append(f"metadata {name}: " + ", ".join(f"{k}={v}" for k, v in meta.items()))
    _emit(args, d, "\n".join(lines))
    return 0


def _axes(d: dict[str, Any] | None, keys: tuple[str, ...]) -> str:
    return "  ".join(f"{k}={_fmt(None if d is None else d[k])}" for k in keys)


def _summary_text(m: dict[str, Any]) -> str:
    ned, body, wrench = runseries.NED, runseries.BODY, runseries.WRENCH
    if "z" in m["rmse"]:  # a 4-DOF run: the depth error, w and the heave force too
        ned, body, wrench = runseries.NED4, runseries.BODY4, runseries.WRENCH4
    lines = [f"ticks {m['ticks']}, duration {m['duration_s']:.2f} s, "
             f"steady window from {m['steady_from_s']:g} s",
             f"rmse            {_axes(m['rmse'], ned)}",
             f"mse             {_axes(m['mse'], ned)}",
             f"rmse_steady     {_axes(m['rmse_steady'], ned)}",
             f"max_abs_steady  {_axes(m['max_abs_steady'], ned)}",
             f"observer_rmse   {_axes(m['observer_rmse'], body)}",
             f"tau_rms         {_axes(m['tau_rms'], wrench)}",
             f"tau_peak        {_axes(m['tau_peak'], wrench)}",
             f"tau_limits      {_axes(m['tau_limits'], wrench) if m.get('tau_limits') else '- (no saturation)'}",
             f"saturation      {_fmt(m['saturation_fraction'], '.1%')}"]
    if m["loop"]:
        lp = m["loop"]
        lines.append(f"loop lateness_ms p50={_fmt(lp['lateness_ms']['p50'])} "
                     f"p99={_fmt(lp['lateness_ms']['p99'])} max={_fmt(lp['lateness_ms']['max'])}"
                     f"  compute_us p50={_fmt(lp['compute_us']['p50'])} "
                     f"p99={_fmt(lp['compute_us']['p99'])}  missed={lp['missed_deadlines']}")
    if m.get("current"):
        c = m["current"]
        mean = c["steady_mean"]
        lines.append(f"current         last {c['last']['speed_mps']:.3f} m/s to {c['last']['direction_deg']:.0f} deg "
                     f"+-{c['last']['uncertainty_mps']:.3f}"
                     + (f", steady mean {mean['speed_mps']:.3f} m/s to {mean['direction_deg']:.0f} deg" if mean else "")
                     + f", max {c['max_speed_mps']:.3f} m/s")
        if "down_force_n" in c["last"]:  # dof 4: the vertical component
            lines.append(f"  vertical      last {c['last']['down_force_n']:+.3f} N (+ down; as a current "
                         f"{c['last']['down_mps']:+.3f} m/s)"
                         + (f", steady mean {mean['down_force_n']:+.3f} N ({mean['down_mps']:+.3f} m/s)"
                            if mean else "")
                         + f", max |force| {c['max_abs_down_force_n']:.3f} N")
    fs = m["failsafe_events"]
    lines.append(f"failsafe events {fs['count']}")
    lines += [f"  {ev['t_s']:8.2f} s  {ev['from']} -> {ev['to']}: {ev['reason']}"
              for ev in fs["events"]]
    return "\n".join(lines)


def _summary(args: argparse.Namespace) -> int:
    """The metrics; of an unfinished file, those of its readable part, flagged (``finished``:
    false, ``truncated``: why), with a warning on stderr and exit 1 (as ``check``)."""
    s = _scan(args.file, runseries.RUN_TOPICS)
    m = metrics.summarize(s, args.steady_from)
    if not s.finished:
        m.update(finished=False, truncated=s.truncated)
        print(f"auvftc log: warning: {args.file} is unfinished ({s.truncated}): these are the metrics of its "
              f"readable part; `auvftc log recover` makes a finished copy", file=sys.stderr)
    _emit(args, m, _summary_text(m))
    return 0 if s.finished else 1


def _plot(args: argparse.Namespace) -> int:
    extras.require("plot", "log plot")
    from auvftc.tools.logs import plots

    s = _scan(args.file, runseries.RUN_TOPICS)
    steady = args.steady_from
    if steady is None:
        steady = float((s.config() or {}).get("simulation", {}).get("steady_from_s", metrics.STEADY_FROM_S))
    paths = plots.plot_run(runseries.run_series(s), args.out, title=s.path.stem, steady_from_s=steady)
    _emit(args, {"file": args.file, "plots": [str(p) for p in paths]},
          "\n".join(str(p) for p in paths))
    return 0


def _export(args: argparse.Namespace) -> int:
    s = _scan(args.file, {args.topic})
    if args.out:
        with open(args.out, "w", encoding="utf-8", newline="") as f:
            n = export.export_rows(s, args.topic, args.format, f)
        msg = {"file": args.file, "topic": args.topic, "format": args.format, "rows": n,
               "out": args.out}
        _emit(args, msg, f"{n} rows of {args.topic} -> {args.out}")
    else:
        export.export_rows(s, args.topic, args.format, sys.stdout)
    return 0


def _tlog(args: argparse.Namespace) -> int:
    d = export.write_tlog(_scan(args.file, {"/mavlink/in", "/mavlink/out"}), args.out,
                          args.direction)
    _emit(args, d, f"{d['frames']} frames -> {d['out']}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    scans = [_scan(f, runseries.RUN_TOPICS) for f in args.files]
    d = metrics.compare(scans, args.steady_from)
    if args.out:
        extras.require("plot", "log compare --out")
        from auvftc.tools.logs import plots

        runs = [(r["label"], runseries.run_series(s)) for r, s in zip(d["runs"], scans)]
        d["plot"] = str(plots.plot_compare_xy(runs, Path(args.out) / "compare_xy.png"))
    width = max(len(r["label"]) for r in d["runs"]) + 2
    head = (f"{'method':<{width}}{'X':>10}{'Y':>10}{'psi':>10}   "
            f"{'X_steady':>10}{'Y_steady':>10}{'psi_steady':>11}   {'tau_rms X/Y/N':>22}")
    lines = ["RMSE over the whole run (X, Y [m], psi [rad]) and after the transient", head]
    for r in d["runs"]:
        rm, rs, tr = r["rmse"], r["rmse_steady"], r["tau_rms"]
        lines.append(f"{r['label']:<{width}}{_fmt(rm['x']):>10}{_fmt(rm['y']):>10}"
                     f"{_fmt(rm['psi']):>10}   {_fmt(rs['x']):>10}{_fmt(rs['y']):>10}"
                     f"{_fmt(rs['psi']):>11}   "
                     f"{_fmt(tr['x'], '.3g')}/{_fmt(tr['y'], '.3g')}/{_fmt(tr['n'], '.3g'):>6}")
    if "plot" in d:
        lines.append(d["plot"])
    _emit(args, d, "\n".join(lines))
    return 0


def _check(args: argparse.Namespace) -> int:
    d = logrepair.check(args.file)
    state = "OK" if d["ok"] else "PROBLEMS: " + "; ".join(d["problems"])
    _emit(args, d, f"{d['file']}: {state}\n"
                   f"finished {d['finished']}, summary {d['summary_present']}, "
                   f"statistics match {d['statistics_match']}, {d['chunks']} chunks, "
                   f"{d['messages']} messages on {d['channels']} channels, "
                   f"{d['unreadable_tail_bytes']} unreadable tail bytes")
    return 0 if d["ok"] else 1


def _recover(args: argparse.Namespace) -> int:
    d = logrepair.recover(args.file, args.out, progress=_progress())
    _end_progress()
    if d["messages"] == 0:
        raise CommandError(f"{args.file}: no complete messages to recover")
    _emit(args, d, f"recovered {d['messages']} messages on {d['channels']} channels, "
                   f"{d['span_s']:.3f} s -> {d['out']}")
    return 0


_ACTIONS = {"info": _info, "summary": _summary, "plot": _plot, "export": _export,
            "tlog": _tlog, "compare": _compare, "check": _check, "recover": _recover, "yaw": yaw_oscillation.main}


def main(args: argparse.Namespace) -> int:
    try:
        return _ACTIONS[args.log_command](args)
    except LogError as exc:
        raise CommandError(str(exc)) from None
    except BrokenPipeError:
        raise  # the reader of stdout went away: the CLI stops quietly
    except OSError as exc:
        raise CommandError(f"{exc.filename or ''}: {exc.strerror or exc}") from None
