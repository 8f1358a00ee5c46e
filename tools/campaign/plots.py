"""Box plots of a campaign's figures (one PNG per figure, next to the report; matplotlib)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from auvftc.tools.campaign.results import FIGURES


def box_plots(agg: dict[str, Any], report: Path) -> tuple[dict[str, Path], str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Patch
    except ImportError:
        return {}, "(box plots need matplotlib: pip install 'auvftc[plot]')"
    values: dict[tuple[str, str, str], list[float]] = agg.get("_values", {})
    scen, ctrls = agg["scenarios"], agg["controllers"]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    out = {}
    for fig, label in FIGURES:
        f, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(scen) * len(ctrls) + 1), 4))
        data, pos, cols = [], [], []
        for i, sc in enumerate(scen):
            for j, c in enumerate(ctrls):
                v = values.get((fig, sc, c), [])
                if v:
                    data.append(v)
                    pos.append(i * (len(ctrls) + 1) + j)
                    cols.append(colours[j % len(colours)])
        if data:
            bp = ax.boxplot(data, positions=pos, widths=0.7, patch_artist=True)
            for patch, col in zip(bp["boxes"], cols):
                patch.set_facecolor(col)
                patch.set_alpha(0.6)
        ax.set_xticks([i * (len(ctrls) + 1) + (len(ctrls) - 1) / 2 for i in range(len(scen))])
        ax.set_xticklabels(scen, rotation=15)
        ax.set_ylabel(label, fontsize=8)
        ax.legend(handles=[Patch(color=colours[j % len(colours)], alpha=0.6, label=c) for j, c in enumerate(ctrls)],
                  fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        f.tight_layout()
        png = report.with_name(f"{report.stem}_{fig}.png")
        f.savefig(png, dpi=100)
        plt.close(f)
        out[fig] = png
    return out, ""
