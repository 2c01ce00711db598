"""The analysis part's commands: a study export -> the paper's statistics and report, and
simulated exports. Found by ``lipsync`` through the ``lipsync.commands`` entry point."""

from __future__ import annotations

import sys

from lipsync_core.errors import InputError

TITLE = "analysis: the study export -> statistics, tables, report"
ORDER = 40


def cmd_analyze(args) -> int:
    from analysis.load import load_export
    from analysis.report import write_outputs
    from analysis.run import analyze

    data = load_export(args.export)
    stats, tables = analyze(data, args.adjust)
    write_outputs(stats, tables, args.output, html_report=not args.no_html)
    r = stats["ratings"]
    print(f"{stats['participants']['analysed']} participants analysed, "
          f"{len(stats['participants']['excluded'])} excluded; overall rating "
          + ", ".join(f"{m} {r[m]['overall']['mean']:.2f}% (SD {r[m]['overall']['sd']:.2f})"
                      for m in stats["methods"]) + f"; wrote {args.output}/stats.json, report.html")
    for e in stats["participants"]["excluded"] + stats["flags"]:
        print(f"  excluded {e['participant_id']} ({e['scope']}): {e['reason']}", file=sys.stderr)
    return 0


def cmd_simulate(args) -> int:
    from analysis.simulate import simulate_export

    if args.n < 2:
        raise InputError("need at least 2 participants", "-n")
    simulate_export(args.output, args.n, args.seed, args.effect)
    print(f"wrote a simulated export of {args.n} participants to {args.output}/")
    return 0


def register(commands) -> None:
    p = commands.add("analyze", "study export or data folder -> stats.json, tables, report.html", cmd_analyze)
    p.add_argument("export", help="study export folder (the CSV contract) or a study's data folder")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--adjust", choices=["holm", "fdr_bh"], help="correct correlation p-values")
    p.add_argument("--no-html", action="store_true", help="skip report.html")

    p = commands.add_verb(("analyze", "simulate"), "a simulated study export (tests, power planning)",
                          cmd_simulate)
    p.add_argument("-n", type=int, default=30, help="participants")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--effect", type=float, default=0.8, help="constraint method's gain, scale points")
    p.add_argument("-o", "--output", required=True)
