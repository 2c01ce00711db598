"""Outputs of a power analysis: power.json, power.csv and power.png (power against participants)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from analysis.power import TESTS
from lipsync_core.fileio import write_atomic

LABELS = {"t_test": "paired t-test", "wilcoxon": "Wilcoxon signed-rank", "lmm": "mixed model"}


def power_table(result: dict) -> pd.DataFrame:
    """One row per participant count: power and its Wilson 95% interval per test."""
    rows = []
    for r in result["rows"]:
        row = {"participants": r["participants"], "sims": r["sims"]}
        for t in TESTS:
            row[t] = r[t]
            row[f"{t}_ci_low"], row[f"{t}_ci_high"] = r[f"{t}_ci95"]
        rows.append(row)
    return pd.DataFrame(rows)


def power_png(result: dict) -> bytes:
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    table = power_table(result)
    for t in TESTS:
        ax.errorbar(table["participants"], table[t], marker="o", capsize=3, label=LABELS[t],
                    yerr=[table[t] - table[f"{t}_ci_low"], table[f"{t}_ci_high"] - table[t]])
    for level in (0.8, 0.9):
        ax.axhline(level, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("participants")
    ax.set_ylabel(f"power (alpha {result['alpha']})")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"Method effect {result['effect_points']:g} scale points on the overall rating\n"
                 f"{result['phrases']} phrases, ICC {result['model']['icc']:.2f}; {result['sims']} "
                 "simulated studies per size (bars: Wilson 95%)", fontsize=10)
    ax.legend(loc="lower right")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def write_power(result: dict, folder: str | Path) -> None:
    """power.json, power.csv, power.png in ``folder`` (each written atomically)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "power.json", json.dumps(result, indent=1) + "\n")
    write_atomic(folder / "power.csv", power_table(result).to_csv(index=False, lineterminator="\n"))
    write_atomic(folder / "power.png", power_png(result))
