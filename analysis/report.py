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
    t = stats["tlx"]
    out["fig10_tlx"] = pd.DataFrame(
        [{"dimension": d, **t[d]} for d in tlx_dimensions() if d in t]
        + ([{"dimension": "overall (weighted)", "rating_mean": t["overall"]["mean"],
             "rating_sd": t["overall"]["sd"]},
            {"dimension": "overall (raw, unweighted)", "rating_mean": t["raw"]["mean"],
             "rating_sd": t["raw"]["sd"]}] if t else []))
    if stats["tests"] and "difference" in next(iter(stats["tests"].values())):
        out["tests"] = pd.DataFrame([{"aspect": a, **{k: v for k, v in t.items() if k != "ci95"},
                                      "ci95_low": t["ci95"][0], "ci95_high": t["ci95"][1]}
                                     for a, t in stats["tests"].items()])
    if stats.get("models"):
        out["models"] = models_table(stats["models"])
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


def _vrux_chart(stats: dict) -> str:
    fig = Figure(figsize=(8, 3.4), layout="constrained")
    ax = fig.subplots()
    comps = list(stats["vrux"])
    v = stats["vrux"]
    ax.bar(comps, [v[c]["mean"] for c in comps], yerr=[v[c]["sd"] or 0 for c in comps], capsize=3,
           color="tab:green")
    ax.set_ylim(0, 100)
    ax.set_ylabel("percent of scale")
    ax.set_title("VR UX components (error bars: +/- 1 SD)")
    ax.set_xticks(range(len(comps)), [c.replace("_", " ") for c in comps], rotation=35, ha="right",
                  fontsize=9)
    return _png(fig)


HEATMAP_MIN_N = 4


def _heatmap(table: pd.DataFrame) -> str | None:
    """The correlation matrix as an image, or None when too few participants vary."""
    cols = [c for c in table.columns
            if table[c].notna().sum() >= HEATMAP_MIN_N and table[c].std() > 0]
    if len(cols) < 2:
        return None
    r = table[cols].corr().to_numpy()
    side = min(16.0, 3.0 + 0.26 * len(cols))  # a readable row per variable
    fig = Figure(figsize=(side + 1.5, side), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(r, vmin=-1, vmax=1, cmap="RdBu_r")
    labels = [c.replace("_", " ").replace(".", ": ") for c in cols]
    ax.set_xticks(range(len(cols)), labels, rotation=90, fontsize=9)
    ax.set_yticks(range(len(cols)), labels, fontsize=9)
    fig.colorbar(im, ax=ax, shrink=0.6, label="Pearson r")
    ax.set_title("Correlations between participant-level variables")
    return _png(fig)


def _forest_chart(models: pd.DataFrame, tests: pd.DataFrame | None) -> str | None:
    """A forest plot: per aspect (and method against the reference), the mixed model's effect
    and the paired t's difference with their CIs, and the ordinal odds ratio with its CI."""
    rows = models[models["lmm_estimate"].notna() | models["odds_ratio"].notna()]
    if rows.empty:
        return None
    labels = [a.replace("_", " ") + (f" ({m})" if models["method"].nunique() > 1 else "")
              for a, m in zip(rows["aspect"], rows["method"], strict=True)]
    y = np.arange(len(rows))[::-1]
    fig = Figure(figsize=(9, 0.42 * len(rows) + 1.3), layout="constrained")
    left, right = fig.subplots(1, 2, sharey=True)
    # the paired t's difference beside each aspect, where two methods were compared
    two = tests is not None and models["method"].nunique() == 1
    paired = {t["aspect"]: t for _, t in tests.iterrows()} if two else {}
    for yi, (_, r) in zip(y, rows.iterrows(), strict=True):
        if pd.notna(r["lmm_estimate"]):  # in percent of the scale, as the paired t's differences are
            e, lo, hi = r["lmm_percent"], r["lmm_ci95_percent_low"], r["lmm_ci95_percent_high"]
            left.errorbar(e, yi + 0.12, xerr=[[e - lo], [hi - e]], fmt="o", color="#3b5b86", capsize=3,
                          label="mixed model" if yi == y[0] else None)
        t = paired.get(r["aspect"])
        if t is not None and pd.notna(t.get("ci95_low")):
            mid = (t["ci95_low"] + t["ci95_high"]) / 2
            left.errorbar(mid, yi - 0.12, xerr=[[mid - t["ci95_low"]], [t["ci95_high"] - mid]], fmt="s",
                          color="#c07a2c", capsize=3, label="paired t" if yi == y[0] else None)
        if pd.notna(r["odds_ratio"]):
            right.errorbar(r["odds_ratio"], yi, xerr=[[r["odds_ratio"] - r["or_ci95_low"]],
                                                      [r["or_ci95_high"] - r["odds_ratio"]]],
                           fmt="o", color="#2c7a4b", capsize=3)
    left.axvline(0, color="#888", lw=1)
    right.axvline(1, color="#888", lw=1)
    right.set_xscale("log")
    left.set_yticks(y, labels)
    left.set_xlabel("effect, percent of the scale (95% CI)")
    right.set_xlabel("odds ratio, ordinal model (95% CI)")
    if left.get_legend_handles_labels()[0]:
        fig.legend(*left.get_legend_handles_labels(), loc="outside upper left", ncols=2, fontsize=8)
    return _png(fig)


def p_text(p) -> str:
    """APA style: '< .001', else three decimals without the leading zero; '' when missing."""
    if p is None or (isinstance(p, float) and not np.isfinite(p)):
        return ""
    return "< .001" if p < 0.001 else f"{p:.3f}".lstrip("0")


def num(v, digits: int = 2) -> str:
    """A number for a table cell; '' when missing or not finite."""
    return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{digits}f}"


def tests_table(tests: pd.DataFrame) -> pd.DataFrame:
    """The tests as a page-wide table: the columns a reader compares, p in APA style."""
    rows = []
    for _, t in tests.iterrows():
        rows.append({
            "aspect": t["aspect"].replace("_", " "), "n": int(t["n"]),
            "t (df)": f"{num(t['t'])} ({num(t['df'], 0)})" if pd.notna(t["t"]) else "",
            "p": p_text(t["p"]), "p Holm": p_text(t.get("p_holm")), "d": num(t["cohen_d"]),
            "95% CI": (f"[{num(t['ci95_low'], 1)}, {num(t['ci95_high'], 1)}]"
                       if t["ci95_low"] is not None and pd.notna(t["ci95_low"]) else ""),
            "W": num(t["w"], 1), "p (W)": p_text(t["p_wilcoxon"]),
            "p (W) Holm": p_text(t.get("p_wilcoxon_holm")),
            "r rb": num(t["rbc"]),
            **({"not computed": t["reason"] if isinstance(t.get("reason"), str) else ""}
               if "reason" in tests.columns else {}),
        })
    return pd.DataFrame(rows)


def models_table(models: dict) -> pd.DataFrame:
    """One row per aspect and method: the mixed model's effect (points, percent, CI, p) and
    the ordinal model's odds ratio (CI, p), or why either was not fitted."""
    rows = []
    for a, block in models.items():
        lm, od = block["lmm"], block["ordinal"]
        methods = list(lm.get("effects") or od.get("effects") or {None: None})
        for m in methods:
            e = (lm.get("effects") or {}).get(m)
            o = (od.get("effects") or {}).get(m)
            v = lm.get("variance") or {}
            rows.append({
                "aspect": a, "method": m,
                "lmm_estimate": e["estimate"] if e else None,
                "lmm_percent": e["estimate_percent"] if e else None,
                "lmm_ci95_low": e["ci95"][0] if e else None, "lmm_ci95_high": e["ci95"][1] if e else None,
                "lmm_ci95_percent_low": e["ci95_percent"][0] if e else None,
                "lmm_ci95_percent_high": e["ci95_percent"][1] if e else None,
                "lmm_p": e["p"] if e else None,
                "var_participant": v.get("participant"), "var_phrase": v.get("phrase"),
                "var_participant_method": v.get("participant_method"), "var_residual": v.get("residual"),
                "lmm_converged": lm.get("converged"), "lmm_reason": lm.get("reason", ""),
                "lmm_boundary": ", ".join(lm.get("boundary") or []),
                "odds_ratio": o["odds_ratio"] if o else None,
                "or_ci95_low": o["ci95"][0] if o else None, "or_ci95_high": o["ci95"][1] if o else None,
                "ordinal_p": o["p"] if o else None, "ordinal_reason": od.get("reason", ""),
                "ordinal_converged": od.get("converged")})
    return pd.DataFrame(rows)


def models_html(table: pd.DataFrame) -> pd.DataFrame:
    """The models as the report shows them."""
    rows = []
    for _, r in table.iterrows():
        fitted = pd.notna(r["lmm_estimate"])
        rows.append({
            "aspect": r["aspect"].replace("_", " "), "method": r["method"] or "",
            "effect, points": num(r["lmm_estimate"]), "effect, %": num(r["lmm_percent"], 1),
            "95% CI (points)": f"[{num(r['lmm_ci95_low'])}, {num(r['lmm_ci95_high'])}]" if fitted else "",
            "p": p_text(r["lmm_p"]),
            "SD participant / phrase / slope / residual": " / ".join(
                num(np.sqrt(r[k]) if pd.notna(r[k]) else None) or "-"
                for k in ("var_participant", "var_phrase", "var_participant_method", "var_residual"))
            if fitted else "",
            "odds ratio [95% CI]": (f"{num(r['odds_ratio'])} [{num(r['or_ci95_low'])}, "
                                    f"{num(r['or_ci95_high'])}]" if pd.notna(r["odds_ratio"]) else ""),
            "p (ordinal)": p_text(r["ordinal_p"]),
            "not fitted / flags": "; ".join(x for x in (
                r["lmm_reason"], "" if r["lmm_converged"] is not False else "mixed model did not converge",
                boundary_note(r.get("lmm_boundary")) if fitted else "",
                f"ordinal: {r['ordinal_reason']}" if r["ordinal_reason"] else "",
                "ordinal model did not converge (estimates shown as fitted)"
                if r.get("ordinal_converged") is False else "") if x)})
    return pd.DataFrame(rows)


#: What a random effect at zero variance means for the method effect's test.
BOUNDARY = {
    "participant_method": "the participants' method preferences vary less than the trials do, so the "
                          "mixed model tests the method against the trial-to-trial noise and its p "
                          "differs from the paired t's (which tests against the participants' spread)",
    "phrase": "the phrases do not differ beyond the trials' noise (no phrase effect to generalise over)",
    "participant": "the participants' own levels do not differ beyond the trials' noise",
}


def boundary_note(names) -> str:
    """Why a mixed model's variance at its boundary (0) matters, for the flags column."""
    if not isinstance(names, str) or not names:
        return ""
    keys = [n.strip() for n in names.split(",") if n.strip()]
    return "; ".join(f"{k.replace('_', '-by-')} variance at its boundary (0): "
                     f"{BOUNDARY.get(k, 'not estimable')}" for k in keys)


def _provenance(m: dict) -> list[str]:
    if m.get("generator"):
        seed, n, effect = (html.escape(str(m.get(k))) for k in ("seed", "participants", "effect"))
        return [f"<li>simulated by <code>{html.escape(m['generator'])}</code>: seed {seed}, {n} "
                f"participants, effect {effect} scale points; no protocol or stimuli were involved</li>"]
    out = []
    for key, what in (("protocol_sha256", "protocol"), ("stimuli_sha256", "stimulus set")):
        v = m.get(key)
        out.append(f"<li>{what} sha256: <code>{html.escape(v)}</code></li>" if v
                   else f"<li>{what}: not recorded in the export's manifest</li>")
    return out


def _apa(df: pd.DataFrame, columns) -> pd.DataFrame:
    """``columns`` of p-values as the report prints every p (APA style, `p_text`)."""
    return df.assign(**{c: df[c].map(p_text) for c in columns if c in df.columns})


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
        "img{max-width:100%}code{background:#f4f4f4;padding:1px 4px}div.wide{overflow-x:auto}"
        "table.t td:first-child,table.t th:first-child{text-align:left}</style></head><body>",
        "<h1>Lip-sync study report</h1>",
        f"<p>{stats['participants']['analysed']} participants analysed; methods: "
        f"{', '.join(map(html.escape, stats['methods']))}.</p>",
        "<h2>Ratings (Fig. 8)</h2>",
        f"<img alt='ratings' src='data:image/png;base64,{_ratings_chart(stats)}'>",
        _html_table(figures["fig8_ratings"]),
    ]
    if "tests" in figures:
        first = next(iter(stats["tests"].values()))
        parts += ["<h2>Tests between methods</h2><p>Paired t-test (Cohen's d, 95% CI of the mean "
                  f"difference, {html.escape(first['difference'])}) and Wilcoxon signed-rank (W, "
                  "rank-biserial r) per aspect; Holm correction across the seven aspects.</p>",
                  "<div class='wide'>", _html_table(tests_table(figures["tests"])), "</div>"]
    if "models" in figures:
        parts += ["<h2>Mixed and ordinal models</h2>",
                  "<p><b>Mixed model</b> (rating ~ method + (1 | participant) + (1 | phrase) + "
                  "(0 + method | participant), REML): the method's effect in scale points and percent of "
                  "the scale, with participants <i>and</i> phrases treated as samples, so the result "
                  "speaks for other phrases too, not just these; the SDs say how much ratings vary "
                  "between participants, phrases, participants' method preferences and trials.</p>",
                  "<p><b>Ordinal model</b> (cumulative logit of the raw scale points, method centred "
                  "within participant, errors clustered by participant): the odds ratio of a higher "
                  "rating on that statement under the method, respecting that a 7-point scale is "
                  "ordered categories, not a ruler.</p>",
                  "<div class='wide'>", _html_table(models_html(figures["models"])), "</div>"]
        forest = _forest_chart(figures["models"], figures.get("tests"))
        if forest:
            parts += ["<p><b>Every aspect's effect</b> with its 95% CI: the mixed model's (percent of "
                      "the scale; the paired t's mean difference beside it, where two methods were "
                      "compared) and the ordinal model's odds ratio (log scale; 1 is no effect).</p>",
                      f"<img alt='forest plot' src='data:image/png;base64,{forest}'>"]
    if stats["tlx"]:
        parts += ["<h2>NASA-TLX (Fig. 10)</h2>",
                  f"<img alt='tlx' src='data:image/png;base64,{_tlx_chart(stats)}'>",
                  "<p>The overall workload is the weighted TLX (ratings weighted by the 15 pairwise "
                  "choices, divided by 15); the raw (unweighted) mean of the six ratings is beside it.</p>",
                  _html_table(figures["fig10_tlx"])]
    if stats["vrux"]:
        parts += ["<h2>VR UX questionnaire (Fig. 9)</h2>",
                  f"<img alt='vrux' src='data:image/png;base64,{_vrux_chart(stats)}'>",
                  _html_table(figures["fig9_vrux"])]
    heat = _heatmap(tables["variables"])
    parts += ["<h2>Correlations (section V-B)</h2>",
              f"<img alt='heatmap' src='data:image/png;base64,{heat}'>" if heat else
              f"<p>Not computed: correlations need at least {HEATMAP_MIN_N} participants whose values "
              f"vary (this export has {stats['participants']['analysed']}).</p>",
              "<p>Significant at .05 (*), .01 (**), .005 (***)"
              + (f", after {html.escape(stats['correlation_adjustment'])} correction"
                 if stats["correlation_adjustment"] else "") + ":</p>",
              _html_table(sig.assign(p=sig["p"].map(p_text)), 3) if len(sig) else "<p>none</p>",
              "<h2>Exclusions and flags</h2>",
              _html_table(excl) if len(excl) else "<p>none</p>",
              "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in stats["notes"]) + "</ul>",
              "<h2>Checks against the paper</h2><p>p recomputed from each reported r with n = 30.</p>",
              _html_table(_apa(pd.DataFrame(stats["paper_checks"]), ("p_printed", "p_recomputed")), 3),
              "<h2>Provenance</h2><ul>", *_provenance(m),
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
        import warnings

        with warnings.catch_warnings():  # matplotlib's on degenerate data: the report says it
            warnings.simplefilter("ignore")
            write_atomic(folder / "report.html", report_html(stats, tables, figures))
