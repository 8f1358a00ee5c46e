"""``auvftc campaign SUITE --out DIR [--report R.md]``: load the suite, expand it, run what is not
in DIR's results yet, aggregate, report (the package docstring has the suite format)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auvftc.errors import CommandError
from auvftc.tools.campaign.draws import expand
from auvftc.tools.campaign.engine import Engine, Progress, run_campaign
from auvftc.tools.campaign.load import load_suite
from auvftc.tools.campaign.report import fmt_ci, report_preamble, write_report
from auvftc.tools.campaign.results import RESULTS_FILE, Results, row_columns
from auvftc.tools.campaign.stats import aggregate, report_values
from auvftc.tools.campaign.suite import CONTROLLERS


def add_engine_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers N`` | ``--scheduler URL``: where the runs go (also ``auvftc tune``)."""
    eng = p.add_mutually_exclusive_group()
    eng.add_argument("--workers", type=int, metavar="N",
                     help="local Dask cluster of N single-threaded worker processes (default: one per core)")
    eng.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="use an existing Dask scheduler")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("suite", metavar="SUITE",
                   help="a campaign YAML (with scenarios:), a directory of scenario configs, or one config")
    p.add_argument("--controllers", metavar="LIST", help=f"comma-separated, from {','.join(CONTROLLERS)} "
                   "(default: the campaign's controllers, else all)")
    p.add_argument("--seeds", type=int, metavar="N", help="noise seeds per run (default: the campaign's, else 1)")
    p.add_argument("--draws", type=int, metavar="N", help="perturbation draws per scenario (default: the campaign's)")
    add_engine_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help=f"results directory ({RESULTS_FILE}, logs/)")
    p.add_argument("--report", metavar="FILE.md", help="write a Markdown report and box plots (PNG) next to it "
                   "(text of an existing FILE.md above its '# Campaign report:' heading is kept)")
    p.add_argument("--preamble", metavar="FILE", help="put this file's text above the report (instead of the "
                   "text kept from an existing report)")
    gains = p.add_mutually_exclusive_group()
    gains.add_argument("--gains", action="append", default=[], metavar="CONTROLLER=FILE",
                       help="merge this gains file (as `auvftc tune --out` writes) into the scenarios' configs "
                            "for CONTROLLER's runs, over the campaign's gains: (repeatable)")
    gains.add_argument("--no-gains", action="store_true",
                       help="ignore the campaign's gains: (every run takes its scenario's own gains)")
    p.add_argument("--keep-logs", action="store_true", help="record every run to DIR/logs/*.mcap")
    p.add_argument("--retry-failed", action="store_true", help="run again the runs whose rows have an error")
    p.epilog = "--config is not used: every scenario is a full config of its own."


def parse_controllers(text: str | None, default: Sequence[str]) -> tuple[str, ...]:
    if not text:
        return tuple(default)
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    bad = [c for c in names if c not in CONTROLLERS]
    if bad or not names:
        raise CommandError(f"--controllers: expected a comma-separated list from {','.join(CONTROLLERS)}, "
                           f"got {text!r}")
    return names


def parse_gains(items: Sequence[str]) -> dict[str, str]:
    """``--gains CONTROLLER=FILE`` items -> {controller: file}."""
    out = {}
    for item in items:
        ctrl, sep, f = item.partition("=")
        if not sep or ctrl not in CONTROLLERS or not f:
            raise CommandError(f"--gains: expected CONTROLLER=FILE with CONTROLLER from {','.join(CONTROLLERS)}, "
                               f"got {item!r}")
        if ctrl in out:
            raise CommandError(f"--gains: {ctrl} given twice")
        out[ctrl] = f
    return out


def _positive(name: str, v: int | None) -> None:
    if v is not None and v < 1:
        raise CommandError(f"{name} must be >= 1, got {v}")


def main(args: argparse.Namespace) -> int:
    for name in ("seeds", "draws", "workers"):
        _positive(f"--{name}", getattr(args, name))
    preamble = None
    if args.preamble:
        if not args.report:
            raise CommandError("--preamble needs --report FILE.md")
        try:
            preamble = Path(args.preamble).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise CommandError(f"--preamble {args.preamble}: cannot read: {getattr(exc, 'strerror', None) or exc}") \
                from None
    suite = load_suite(args.suite, parse_gains(args.gains), use_gains=not args.no_gains)
    controllers = parse_controllers(args.controllers, suite.controllers)
    specs = expand(suite, controllers, args.seeds or suite.seeds, args.draws or suite.draws)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f"--out {out}: {exc.strerror or exc}") from None
    columns = row_columns(specs)
    results = Results(out / RESULTS_FILE, columns)
    engine = None
    try:
        todo = len(specs) - len(results.done_ids(args.retry_failed) & {s.run_id for s in specs})
        if todo:
            engine = Engine(args.workers, args.scheduler)
        counts = run_campaign(engine, specs, results, logs_dir=out.resolve() / "logs" if args.keep_logs else None,
                              retry_failed=args.retry_failed,
                              progress=Progress(todo)) if todo else {
            "runs": len(specs), "skipped": len(specs), "computed": 0, "failed": 0, "tasks": 0}
    finally:
        results.close()
        if engine is not None:
            engine.close()
    ids = {s.run_id for s in specs}
    rows = [r for r in results.rows if r["run_id"] in ids]
    agg = aggregate(rows)
    counts["failed_total"] = sum(1 for r in {r["run_id"]: r for r in rows}.values() if r.get("error"))
    if args.report:
        agg["_values"] = report_values(rows)
        report = Path(args.report)
        write_report(agg, report, suite.source, counts, report_preamble(report) if preamble is None else preamble)
        agg.pop("_values")
    summary = {"suite": suite.source, "results": str(results.path), **counts, "report": args.report,
               "accelerator": None if engine is None else engine.accelerator, **agg}
    if args.json:
        print(json.dumps(summary))
    else:
        print(_fmt(summary))
    return 0



def _fmt(s: dict[str, Any]) -> str:
    lines = [f"campaign {s['suite']}: {s['runs']} runs ({s['computed']} computed, {s['skipped']} already done, "
             f"{s['failed_total']} with an error) -> {s['results']}"]
    lines.append(f"  {'scenario':<24} {'controller':<10} {'runs':>5} {'failed':>6}  median steady pos RMSE [m]")
    for g in s["groups"]:
        f = g["figures"]["pos_rmse"]
        lines.append(f"  {g['scenario']:<24} {g['controller']:<10} {g['runs']:>5} {g['failed']:>6}  "
                     f"{fmt_ci(f.get('median'))}")
    if s.get("report"):
        lines.append(f"  report: {s['report']}")
    if s.get("accelerator"):
        a = s["accelerator"]
        lines.append(f"  workers: {a['workers']}, accelerator {', '.join(a['status'])}; compiled on "
                     f"{a['compiled_on']}, warm-up {a['warm_up_s']:.1f} s")
    return "\n".join(lines)
