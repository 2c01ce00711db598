"""Outputs of an analysis: stats.json, CSV tables shaped like the paper's figures, report.html
(self-contained: charts embedded as PNG)."""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from lipsync_core.fileio import write_atomic
from study_app.contract import aspects, tlx_dimensions


def _json_safe(obj):
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    return obj


def figure_tables(stats: dict) -> dict[str, pd.DataFrame]:
    """The paper's figures as tables: fig8 (aspects x methods), fig9 (VR UX), fig10 (TLX),
    the tests, and the correlations."""
    rows = []
    for a in [*aspects(), "overall"]:
        row = {"aspect": a}
        for m in stats["methods"]:
            row[f"{m}_mean"] = stats["ratings"][m][a]["mean"]
            row[f"{m}_sd"] = stats["ratings"][m][a]["sd"]
        rows.append(row)
    out = {"fig8_ratings": pd.DataFrame(rows)}
    out["fig9_vrux"] = pd.DataFrame([{"component": c, **v} for c, v in stats["vrux"].items()])
    out["fig10_tlx"] = pd.DataFrame(
        [{"dimension": d, **stats["tlx"][d]} for d in tlx_dimensions() if d in stats["tlx"]]
        + ([{"dimension": "overall", "rating_mean": stats["tlx"]["overall"]["mean"],
             "rating_sd": stats["tlx"]["overall"]["sd"]}] if stats["tlx"] else []))
    if stats["tests"] and "t" in next(iter(stats["tests"].values())):
        out["tests"] = pd.DataFrame([{"aspect": a, **{k: v for k, v in t.items() if k != "ci95"},
                                      "ci95_low": t["ci95"][0], "ci95_high": t["ci95"][1]}
                                     for a, t in stats["tests"].items()])
    corr = pd.DataFrame(stats["correlations"])
    if len(corr):
        ci = corr.pop("ci95")
        corr["ci95_low"] = [c[0] if c else None for c in ci]
        corr["ci95_high"] = [c[1] if c else None for c in ci]
    out["correlations"] = corr
    return out


def _png(fig: Figure) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return base64.b64encode(buf.getvalue()).decode()


def _ratings_chart(stats: dict) -> str:
    fig = Figure(figsize=(9, 4), layout="constrained")
    ax = fig.subplots()
    names = [*aspects(), "overall"]
    x = np.arange(len(names))
    w = 0.8 / len(stats["methods"])
    for i, m in enumerate(stats["methods"]):
        r = stats["ratings"][m]
        ax.bar(x + i * w, [r[a]["mean"] for a in names], w, yerr=[r[a]["sd"] for a in names],
               capsize=3, label=m)
    ax.set_xticks(x + w * (len(stats["methods"]) - 1) / 2, [n.replace("_", "-") for n in names],
                  rotation=20)
    ax.set_ylabel("percent")
    ax.set_ylim(0, 100)
    ax.set_title("Ratings per aspect (error bars: +/- 1 SD)")
    ax.legend()
    return _png(fig)


def _tlx_chart(stats: dict) -> str:
    fig = Figure(figsize=(7, 3.2), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    dims = [d for d in tlx_dimensions() if d in stats["tlx"]]
    t = stats["tlx"]
    ax1.bar(dims, [t[d]["rating_mean"] for d in dims], yerr=[t[d]["rating_sd"] for d in dims], capsize=3)
    ax1.set_title("TLX ratings (0-20)")
    ax2.bar(dims, [t[d]["weight_mean"] for d in dims], yerr=[t[d]["weight_sd"] for d in dims],
            capsize=3, color="tab:orange")
    ax2.set_title("TLX weights (0-5)")
    for ax in (ax1, ax2):
        ax.tick_params(axis="x", rotation=45, labelsize=8)
    return _png(fig)


def _heatmap(table: pd.DataFrame) -> str:
    cols = [c for c in table.columns if table[c].notna().sum() > 3 and table[c].std() > 0]
    r = table[cols].corr().to_numpy()
    fig = Figure(figsize=(10, 9), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(r, vmin=-1, vmax=1, cmap="RdBu_r")
    ax.set_xticks(range(len(cols)), cols, rotation=90, fontsize=6)
    ax.set_yticks(range(len(cols)), cols, fontsize=6)
    fig.colorbar(im, ax=ax, shrink=0.6, label="Pearson r")
    ax.set_title("Correlations between participant-level variables")
    return _png(fig)


def _html_table(df: pd.DataFrame, digits: int = 2) -> str:
    return df.to_html(index=False, float_format=lambda v: f"{v:.{digits}f}", border=0,
                      classes="t", na_rep="")


def report_html(stats: dict, tables: dict, figures: dict[str, pd.DataFrame]) -> str:
    """A self-contained HTML report."""
    m = stats["provenance"]["manifest"]
    sig = figures["correlations"]
    if len(sig):
        sig = sig[sig["mark"] != ""]
    excl = pd.DataFrame(stats["participants"]["excluded"] + stats["flags"],
                        columns=["participant_id", "scope", "reason"])
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>Lip-sync study report</title>",
        "<style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table.t{border-collapse:collapse;font-size:13px}table.t td,table.t th{padding:3px 8px;"
        "border-bottom:1px solid #ddd;text-align:right}table.t th{background:#f4f4f4}"
        "img{max-width:100%}code{background:#f4f4f4;padding:1px 4px}</style></head><body>",
        "<h1>Lip-sync study report</h1>",
        f"<p>{stats['participants']['analysed']} participants analysed; methods: "
        f"{', '.join(map(html.escape, stats['methods']))}.</p>",
        "<h2>Ratings (Fig. 8)</h2>",
        f"<img alt='ratings' src='data:image/png;base64,{_ratings_chart(stats)}'>",
        _html_table(figures["fig8_ratings"]),
    ]
    if "tests" in figures:
        parts += ["<h2>Tests between methods</h2><p>Paired t-test and Wilcoxon signed-rank per aspect; "
                  "Holm correction across the seven aspects.</p>", _html_table(figures["tests"], 4)]
    if stats["tlx"]:
        parts += ["<h2>NASA-TLX (Fig. 10)</h2>",
                  f"<img alt='tlx' src='data:image/png;base64,{_tlx_chart(stats)}'>",
                  _html_table(figures["fig10_tlx"])]
    if stats["vrux"]:
        parts += ["<h2>VR UX questionnaire (Fig. 9)</h2>", _html_table(figures["fig9_vrux"])]
    parts += ["<h2>Correlations (section V-B)</h2>",
              f"<img alt='heatmap' src='data:image/png;base64,{_heatmap(tables['variables'])}'>",
              "<p>Significant at .05 (*), .01 (**), .005 (***)"
              + (f", after {html.escape(stats['correlation_adjustment'])} correction"
                 if stats["correlation_adjustment"] else "") + ":</p>",
              _html_table(sig, 3) if len(sig) else "<p>none</p>",
              "<h2>Exclusions and flags</h2>",
              _html_table(excl) if len(excl) else "<p>none</p>",
              "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in stats["notes"]) + "</ul>",
              "<h2>Checks against the paper</h2><p>p recomputed from each reported r with n = 30.</p>",
              _html_table(pd.DataFrame(stats["paper_checks"]), 6),
              "<h2>Provenance</h2><ul>",
              f"<li>protocol sha256: <code>{html.escape(str(m.get('protocol_sha256')))}</code></li>",
              f"<li>stimuli sha256: <code>{html.escape(str(m.get('stimuli_sha256')))}</code></li>",
              "".join(f"<li>{html.escape(k)} {html.escape(str(v))}</li>"
                      for k, v in stats["provenance"]["versions"].items()),
              "</ul></body></html>"]
    return "\n".join(parts)


def write_outputs(stats: dict, tables: dict, folder: str | Path, html_report: bool = True) -> None:
    """Write stats.json, the figure CSVs and report.html into ``folder`` (each atomically)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "stats.json", json.dumps(_json_safe(stats), indent=1) + "\n")
    figures = figure_tables(stats)
    for name, df in figures.items():
        write_atomic(folder / f"{name}.csv", df.to_csv(index=False, lineterminator="\n"))
    if html_report:
        write_atomic(folder / "report.html", report_html(stats, tables, figures))
