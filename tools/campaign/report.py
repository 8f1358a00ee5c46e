"""The Markdown campaign report (``--report FILE.md``): the statistics tables, the win matrix,
the errors, the box plots next to it; hand-written text above its heading is kept."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auvftc.tools.campaign.plots import box_plots
from auvftc.tools.campaign.results import FIGURES
from auvftc.tools.campaign.stats import BOOTSTRAP_RESAMPLES
from auvftc.tools.campaign.suite import controller_order


def fmt_ci(d: dict[str, float] | None) -> str:
    if not d:
        return "–"
    return f"{d['value']:.4g} [{d['lo']:.4g}, {d['hi']:.4g}]"


REPORT_HEADING = "# Campaign report: "


def report_preamble(path: Path) -> str:
    """The hand-written text of an existing report above its generated part (the first line that
    starts with :data:`REPORT_HEADING`); "" if there is no file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return ""
    if text.startswith(REPORT_HEADING):
        return ""
    return text.partition("\n" + REPORT_HEADING)[0].strip()  # no generated part: all of it is kept


def write_report(agg: dict[str, Any], path: Path, title: str, counts: dict[str, int],
                 preamble: str = "") -> list[Path]:
    """Markdown report at ``path`` (``preamble`` above it) and one box-plot PNG per figure next to it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    pngs, plot_note = box_plots(agg, path)
    lines = [preamble.strip(), ""] if preamble.strip() else []
    lines += [f"{REPORT_HEADING}{title}", "",
              f"{counts.get('runs', 0)} runs ({counts.get('failed_total', 0)} with an error). Statistics are over "
              "the runs without an error; brackets are 95 % percentile-bootstrap intervals "
              f"({BOOTSTRAP_RESAMPLES} resamples).", ""]
    lines += _gains_lines(agg["groups"])
    for fig, label in FIGURES:
        lines += [f"## {label}", "", "| scenario | controller | n | failed | median | mean | p95 |",
                  "|---|---|---|---|---|---|---|"]
        for g in agg["groups"]:
            f = g["figures"][fig]
            lines.append(f"| {g['scenario']} | {g['controller']} | {f['n']} | {g['failed']} | "
                         f"{fmt_ci(f.get('median'))} | {fmt_ci(f.get('mean'))} | {fmt_ci(f.get('p95'))} |")
        png = pngs.get(fig)
        lines += ["", f"![{fig}]({png.name})" if png else "", ""]
    ctrls = agg["controllers"]
    lines += ["## Win matrix", "",
              f"Row beats column on this many of the {len(agg['scenarios'])} scenarios, by {agg['win_metric']} "
              "(a scenario where either has no run without an error counts for neither).", "",
              "| | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for a in ctrls:
        lines.append(f"| {a} | " + " | ".join("–" if a == b else str(agg["win_matrix"][a][b]) for b in ctrls) + " |")
    errors = [(g["scenario"], g["controller"], e) for g in agg["groups"] for e in g["errors"]]
    if errors:
        lines += ["", "## Errors", "", *[f"- {sc} / {c}: `{e}`" for sc, c, e in errors]]
    if plot_note:
        lines += ["", plot_note]
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return list(pngs.values())


def _gains_lines(groups: Sequence[dict[str, Any]]) -> list[str]:
    """Which runs took which gains file (nothing when none did)."""
    by: dict[tuple[str, str], list[str]] = {}
    for g in groups:
        for f in g.get("gains", []):
            by.setdefault((g["controller"], f), []).append(g["scenario"])
    if not any(f for _, f in by):
        return []
    lines = ["Gains: " + "; ".join(f"{c} on {', '.join(scs)}: " + (f"`{f}`" if f else "the scenario's own")
                                   for (c, f), scs in sorted(by.items(), key=lambda kv: (controller_order(kv[0][0]),
                                                                                          kv[0][1] == "")))
             + ".", ""]
    return lines
