"""``auvftc bench``'s text summary (:func:`fmt`) and its Markdown table against the performance
targets (:func:`report_markdown`, ``--report``: :func:`write_report`), from one bench result."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from auvftc.tools.reports.bench_dof import fmt_line as dof_line
from auvftc.tools.reports.bench_dof import report_cells as dof_cells

REPORT_BEGIN, REPORT_END = "<!-- bench:begin -->", "<!-- bench:end -->"


def fmt(res: dict[str, Any]) -> str:
    def q(d: dict[str, Any] | None, unit: str) -> str:
        if not d:
            return "n/a"
        return "  ".join(f"{k} {d[k]:.3g} {unit}" for k in ("p50", "p99", "max") if k in d)

    cs = res["control_step_us"]
    lines = [f"auvftc bench ({res['config']}, {res['rate_hz']:g} Hz, substeps {res['substeps']}, "
             f"RBF N = {res['rbf_size']}{', quick' if res['quick'] else ''})",
             f"  control step paper   {q(cs, 'us')}"]
    for k, v in cs["baselines"].items():
        lines.append(f"  control step {k:<7} {q(v, 'us')}")
    for size, v in (res.get("control_step_by_rbf") or {}).items():
        lines.append(f"  control step N={size:<4}  {q(v, 'us')}")
    if res.get("control_step_dof"):
        lines.append(dof_line(res["control_step_dof"]))
    lines.append(f"  full tick            {q(res['tick_us'], 'us')}")
    if res.get("tick_us_paced"):
        lines.append(f"  full tick, paced     {q(res['tick_us_paced'], 'us')}")
    lines.append(f"  simulate             {res['simulate_speedup']:.1f}x real time (paper 1 kHz: "
                 f"{res['simulate_speedup_paper']:.1f}x); accelerator {_accel(res)}")
    plain = res.get("simulate_plain")
    if plain:
        lines.append(f"  simulate, no accel.  {plain['config']['speedup']:.1f}x real time (paper 1 kHz: "
                     f"{plain['paper_table3']['speedup']:.1f}x)")
    lines.append(f"  recorder             {res['recorder_us_per_tick']:.0f} us/tick caller, "
                 f"{res['recorder_writer_us_per_tick']:.0f} us/tick recorder process CPU, "
                 f"{res['log_bytes_per_sim_hour'] / 1e6:.1f} MB per simulated hour")
    if res.get("campaign_runs_per_s"):
        rps, ovh = res["campaign_runs_per_s"], res["campaign_overhead"]
        lines.append(f"  campaign             {rps['1']:.2f} / {rps['2']:.2f} runs/s on 1 / 2 workers "
                     f"({res['campaign_scaling_2w']:.2f}x); overhead {ovh['1']:.1%} / {ovh['2']:.1%}")
        if res.get("campaign_plain"):
            p = res["campaign_plain"]["runs_per_s"]
            lines.append(f"  campaign, no accel.  {p['1']:.2f} / {p['2']:.2f} runs/s on 1 / 2 workers")
    for name, r in (res.get("realtime") or {}).items():
        lines.append(f"  realtime {name:<6}      lateness {q(r['loop_lateness_ms'], 'ms')}; missed "
                     f"{r['missed_deadlines']}; latency {q(r['latency_ms'], 'ms')}")
    if res.get("lockstep_speedup"):
        lines.append(f"  lockstep SITL        {res['lockstep_speedup']:.1f}x real time "
                     f"({res['lockstep_speedup_with_startup']:.1f}x with process start-up)")
    if res.get("live"):
        lv = res["live"]
        lines.append(f"  live view 50 Hz      {lv.get('live_us_per_tick') or 0:.3g} us/tick (reader thread); missed "
                     f"{lv.get('missed_deadlines')}; lateness {q(lv.get('loop_lateness_ms'), 'ms')}; client got "
                     f"{lv.get('received')} messages" if lv.get("live_us_per_tick") is not None
                     else f"  live view            n/a: {lv.get('reason')}")
    if res.get("peak_rss_mb"):
        lines.append(f"  service peak RSS     {res['peak_rss_mb']:.0f} MB")
    if res.get("reason"):
        lines.append(f"  (not measured: {res['reason']})")
    return "\n".join(lines)


def _accel(res: dict[str, Any]) -> str:
    """The accelerator's status and start-up costs, in words."""
    a = res.get("accelerator") or {}
    if "compile_s" not in a:
        return str(a.get("accelerator", "n/a"))
    return (f"{a['accelerator']} (compile {a['compile_s']:.2f} s with a cold cache, {a['cached_s']:.2f} s "
            f"loaded from the cache; import {a['import_s']:.2f} s)")


def _get(res: dict[str, Any], *path: str) -> Any:
    for k in path:
        if not isinstance(res, dict) or res.get(k) is None:
            return None
        res = res[k]
    return res


def _per_tick(fig: dict[str, Any]) -> str:
    """`` (N µs per tick; CPU: M×, K µs)`` of a ``bench_offline.bench_simulate`` figure (a result
    without the CPU time: nothing)."""
    if "cpu_us_per_tick" not in fig:
        return ""
    return f" ({fig['us_per_tick']:.1f} µs per tick; CPU: {fig['speedup_cpu']:.1f}×, {fig['cpu_us_per_tick']:.1f} µs)"


def report_markdown(res: dict[str, Any]) -> str:
    """The figures of one bench result against the targets of the performance issue, as a
    Markdown table (``--report``): every number comes from ``res``; "met?" is computed."""
    def row(name: str, measured: str, target: str, ok: bool | None) -> str:
        return f"| {name} | {measured} | {target} | {'n/a' if ok is None else 'yes' if ok else 'no'} |"

    def within(v: Any, limit: float) -> bool | None:
        return None if v is None else v <= limit

    def both(*oks: bool | None) -> bool | None:
        return None if any(o is None for o in oks) else all(oks)

    cs, tick = res["control_step_us"], res["tick_us"]
    rt50, rt200 = _get(res, "realtime", "50hz"), _get(res, "realtime", "200hz")
    load0, load1 = res["load_start"][0], res["load_end"][0]
    quick = " --quick" if res["quick"] else ""
    lines = [f"`auvftc bench{quick}` on {Path(res['config']).name} ({res['rate_hz']:g} Hz, "
             f"substeps {res['substeps']}, RBF N = {res['rbf_size']}), {res['cpu_count']} CPUs, load average "
             f"(1 min) {load0:.2f} at the start, {load1:.2f} at the end. Generated by `--report`: no number "
             "here is copied by hand.", "",
             "| figure | measured | target | met? |", "|---|---|---|---|"]
    others = ", ".join(f"{k} p50 {b['p50']:.1f}" for k, b in cs["baselines"].items())
    lines.append(row("control step paper p50 / p99", f"{cs['p50']:.1f} / {cs['p99']:.1f} µs ({others})",
                     "25 / 60 µs", both(within(cs["p50"], 25), within(cs["p99"], 60))))
    if res.get("control_step_dof"):
        lines.append(row(*dof_cells(res["control_step_dof"])))
    paced = res.get("tick_us_paced")
    lines.append(row("full tick (parse → tick → encode → record) p50 / p99",
                     f"{tick['p50']:.0f} / {tick['p99']:.0f} µs"
                     + (f" (paced: {paced['p50']:.0f} / {paced['p99']:.0f} µs)" if paced else ""),
                     "p50 150 µs, p99 1 ms", both(within(tick["p50"], 150), within(tick["p99"], 1000))))
    sim = res["simulate"]
    lines.append(row(f"offline simulate, {Path(res['config']).name}", f"{res['simulate_speedup']:.1f}× real time"
                     + _per_tick(sim["config"]), "300×", res["simulate_speedup"] >= 300))
    lines.append(row("offline simulate, paper_table3 at 1 kHz", f"{res['simulate_speedup_paper']:.1f}×"
                     + _per_tick(sim["paper_table3"]), "30×", res["simulate_speedup_paper"] >= 30))
    ls = res.get("lockstep_speedup")
    lines.append(row("lockstep SITL over UDP (control loop)",
                     "n/a" if ls is None else f"{ls:.1f}× ({res['lockstep_speedup_with_startup']:.1f}× with both "
                     "start-ups and the summary)", "15×", None if ls is None else ls >= 15))
    for name, r, p99 in (("50 Hz", rt50, 1.0), ("200 Hz", rt200, None)):
        late, missed = _get(r, "loop_lateness_ms"), _get(r, "missed_deadlines")
        dur, compute = _get(r, "duration_s"), _get(r, "compute_us", "p50")
        measured = ("n/a" if late is None else f"lateness p50 / p99 / max {late['p50']:.2f} / {late['p99']:.2f} / "
                    f"{late['max']:.1f} ms; missed {missed} in {dur:g} s; compute p50 "
                    + ("n/a" if compute is None else f"{compute:.0f} µs"))
        target = ("p99 1 ms, 0 missed in 60 s" if p99 else "0 missed in 60 s")
        ok = None if late is None else (missed == 0 and dur >= 60 and (p99 is None or late["p99"] <= p99))
        lines.append(row(f"realtime {name} SITL", measured, target, ok))
    for name, r in (("50 Hz", rt50), ("200 Hz", rt200)):
        lat, sched = _get(r, "latency_ms"), _get(r, "schedule")
        measured = "n/a" if lat is None else (
            f"{lat['p50']:.2f} / {lat['p99']:.2f} ms from the log's raw frames"
            + (f"; {sched['pose_ticks']} of {r['ticks']} ticks started by a pose" if sched else ""))
        lines.append(row(f"pose arrival → setpoint sent, {name} p50 / p99", measured, "p50 2 ms",
                         None if lat is None else lat["p50"] <= 2.0))
    lines.append(row("recorder on the loop's thread", f"{res['recorder_us_per_tick']:.1f} µs per tick (the recorder "
                     f"process: {res['recorder_writer_us_per_tick']:.0f} µs of CPU per tick)",
                     "a non-blocking hand-off", None))
    lv = res.get("live")
    if lv and lv.get("live_us_per_tick") is not None:
        lines.append(row("live view, a client on a typical layout", f"{lv['live_us_per_tick']:.1f} µs per tick, "
                         f"{lv.get('missed_deadlines')} missed deadlines, {lv.get('received')} messages received",
                         "≤ 50 µs, 0 missed", both(within(lv["live_us_per_tick"], 50),
                                                   lv.get("missed_deadlines") == 0)))
    if res.get("campaign_runs_per_s"):
        rps, ovh = res["campaign_runs_per_s"], res["campaign_overhead"]
        lines.append(row("campaign runs per second, 1 / 2 workers", f"{rps['1']:.2f} / {rps['2']:.2f} "
                         f"({res['campaign_scaling_2w']:.2f}×); overhead {ovh['1']:.1%} / {ovh['2']:.1%}",
                         "≥ 1.7×, ≤ 5 %", both(res["campaign_scaling_2w"] >= 1.7, max(ovh.values()) <= 0.05)))
    lines.append(row("log size per simulated hour (no raw frames)", f"{res['log_bytes_per_sim_hour'] / 1e6:.0f} MB",
                     "", None))
    if res.get("peak_rss_mb"):
        lines.append(row("service peak RSS", f"{res['peak_rss_mb']:.0f} MB", "", None))
    lines += _accelerator_table(res)
    lines += ["", "Control step against the RBF size (paper controller):", "",
              "| RBF centres N | p50 | p99 |", "|---|---|---|"]
    lines += [f"| {n} | {v['p50']:.1f} µs | {v['p99']:.1f} µs |" for n, v in res["control_step_by_rbf"].items()]
    if res.get("reason"):
        lines += ["", f"Not measured: {res['reason']}."]
    return "\n".join(lines) + "\n"


def _accelerator_table(res: dict[str, Any]) -> list[str]:
    """The offline figures with and without the accelerator, side by side (empty when the bench
    ran without it: its figures above are then the plain ones)."""
    plain, cp = res.get("simulate_plain"), res.get("campaign_plain")
    if not plain:
        return ["", f"Accelerator: {_accel(res)}; the offline figures above are without it."]
    sim = res["simulate"]
    suite = res.get("campaign_suite") or {}
    rows = [(f"simulate {Path(res['config']).name}, × real time", sim["config"]["speedup"],
             plain["config"]["speedup"], "×"),
            ("simulate paper_table3 at 1 kHz, × real time", sim["paper_table3"]["speedup"],
             plain["paper_table3"]["speedup"], "×")]
    if cp and res.get("campaign_runs_per_s"):
        rows += [(f"campaign on {k} worker{'s' if k == '2' else ''}, runs/s", res["campaign_runs_per_s"][k],
                  cp["runs_per_s"][k], "") for k in ("1", "2")]
    lines = ["", f"With and without the accelerator, from the same run: {_accel(res)}; without it: "
             "`AUVFTC_NO_JIT=1` (a child process for simulate, Dask workers started with it for the campaign). "
             + (f"Campaign: {Path(suite['source']).name}, {suite['runs']} runs of {suite['sim_s']:g} s (every "
                "scenario and controller, one seed)." if suite else ""), "",
             "| figure | with the accelerator | without | ratio |", "|---|---|---|---|"]
    lines += [f"| {name} | {a:.2f}{unit} | {b:.2f}{unit} | {a / b:.2f}× |" for name, a, b, unit in rows]
    return lines


def write_report(path: str | Path, res: dict[str, Any]) -> None:
    """``report_markdown`` into ``path``: between its markers if it has them, else the whole file."""
    p = Path(path)
    table = report_markdown(res)
    text = p.read_text(encoding="utf-8") if p.exists() else ""
    head, sep, rest = text.partition(REPORT_BEGIN + "\n")
    _, sep2, tail = rest.partition(REPORT_END)
    if sep and sep2:
        p.write_text(f"{head}{REPORT_BEGIN}\n{table}{REPORT_END}{tail}", encoding="utf-8")
    else:
        p.write_text(table, encoding="utf-8")
