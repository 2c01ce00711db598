"""The batch's report: report.csv (a row per line) and report.html (the same, with links to each
line's plot and files), both written atomically."""

from __future__ import annotations

import csv
import html
import io
from pathlib import Path

from lipsync_core.fileio import write_atomic

COLUMNS = ("id", "line", "status", "reason", "duration", "seconds", "speaker", "confidence", "method",
           "exports", "requirements", "constraints", "velocity_limit",
           "bilabial_sealed", "bilabial_held", "labiodental_tucked", "labiodental_held",
           "vowel_sealed_midpoint", "velocity_limited_spans", "flags", "plot")


def rows(outcomes: list) -> list[dict]:
    out = []
    for o in outcomes:
        s = o.summary or {}
        plot = next((f for f in o.files if f.endswith(".curves.png")), None)
        out.append({
            "id": o.line.id, "line": o.line.row, "status": o.status, "reason": o.reason or "",
            "duration": s.get("duration", ""), "seconds": "" if o.seconds is None else f"{o.seconds:.2f}",
            "speaker": o.line.speaker or "", "confidence": s.get("confidence", ""),
            "method": o.line.method, "exports": " ".join(o.line.exports),
            **{k: s.get(k, "") for k in ("requirements", "constraints", "velocity_limit",
                                         "bilabial_sealed", "bilabial_held", "labiodental_tucked",
                                         "labiodental_held")},
            "vowel_sealed_midpoint": s.get("vowel_sealed_midpoint", ""),
            "velocity_limited_spans": s.get("velocity_limited_spans", ""),
            "flags": "; ".join(o.flags), "plot": f"{o.line.id}/{plot}" if plot else ""})
    return out


def write_report(out: Path, outcomes: list, total: int) -> None:
    table = rows(outcomes)
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(table)
    write_atomic(out / "report.csv", buf.getvalue())
    counts = {k: sum(r["status"] == k for r in table) for k in ("ok", "up to date", "failed")}
    flagged = sum(bool(r["flags"]) for r in table)
    kinds: dict[str, int] = {}
    for o in outcomes:
        for f in o.flags:
            kind = f.split(":")[0].rstrip("0123456789/ ")  # "P/B/M sealed 1/2" -> "P/B/M sealed"
            kinds[kind] = kinds.get(kind, 0) + 1
    by_kind = ", ".join(f"{html.escape(k)}: {v}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]))
    head = "".join(f"<th>{html.escape(c.replace('_', ' '))}</th>" for c in COLUMNS if c != "plot")
    body = []
    for r in sorted(table, key=lambda r: (r["status"] != "failed", not r["flags"], r["line"])):
        cells = []
        for c in COLUMNS:
            if c == "plot":
                continue
            v = html.escape(str(r[c]))
            if c == "id" and r["plot"]:
                v = f"<a href='{html.escape(r['plot'])}'>{v}</a>"
            cells.append(f"<td class='{c}'>{v}</td>")
        body.append(f"<tr class='{r['status'].replace(' ', '-')}'>{''.join(cells)}</tr>")
    missing = total - len(table)
    page = (
        "<!doctype html><html><head><meta charset='utf-8'><title>lipsync batch report</title><style>"
        "body{font-family:system-ui,sans-serif;margin:2em}table{border-collapse:collapse;font-size:13px}"
        "td,th{padding:3px 8px;border-bottom:1px solid #ddd;text-align:left}th{background:#f4f4f4}"
        "tr.failed td{background:#fde8e8}td.flags{color:#8a5a00}</style></head><body>"
        "<h1>Batch report</h1>"
        f"<p>{total} lines: {counts['ok']} made in this run, {counts['up to date']} up to date, "
        f"{counts['failed']} failed; {flagged} with QA flags"
        + (f"; {missing} not reached (the run was interrupted: run it again to resume)" if missing else "")
        + ". Failed lines first, then flagged ones; a line's id links to its curve plot.</p>"
        + (f"<p>Lines per flag: {by_kind}.</p>" if by_kind else "")
        + f"<table><tr>{head}</tr>{''.join(body)}</table></body></html>\n")
    write_atomic(out / "report.html", page)
