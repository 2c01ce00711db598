"""The analysis part's commands: a study export -> the paper's statistics and report, and
simulated exports. Found by ``lipsync`` through the ``lipsync.commands`` entry point."""

from __future__ import annotations

import sys

from lipsync_core.errors import InputError

TITLE = "analysis: the study export -> statistics, tables, report"
ORDER = 40


def cmd_analyze(args) -> int:
    from analysis.load import filter_mode, load_export
    from analysis.report import write_outputs
    from analysis.run import analyze

    data = load_export(args.export)
    if args.mode:
        data = filter_mode(data, args.mode)
    if data.participants.empty:
        raise InputError("no participant left to analyse" + (f" in {args.mode} mode" if args.mode else "")
                         + " (every one is excluded; see the reasons with --mode left out)", args.export)
    stats, tables = analyze(data, args.adjust)
    write_outputs(stats, tables, args.output, html_report=not args.no_html)
    r = stats["ratings"]
    print(f"{stats['participants']['analysed']} participants analysed, "
          f"{len(stats['participants']['excluded'])} excluded; overall rating "
          + ", ".join(f"{m} {r[m]['overall']['mean']:.2f}% (SD {r[m]['overall']['sd']:.2f})"
                      for m in stats["methods"]) + f"; wrote {args.output}/stats.json, report.html")
    for e in stats["participants"]["excluded"] + stats["flags"]:
        print(f"  excluded {e['participant_id']} ({e['scope']}): {e['reason']}", file=sys.stderr)
    for note in stats["notes"]:
        print(f"  note: {note}", file=sys.stderr)
    return 0


def cmd_simulate(args) -> int:
    from analysis.simulate import simulate_export

    if args.n < 2:
        raise InputError("need at least 2 participants", "-n")
    simulate_export(args.output, args.n, args.seed, args.effect)
    print(f"wrote a simulated export of {args.n} participants to {args.output}/")
    return 0


def register(commands) -> None:
    p = commands.add("analyze", "study export or data folder -> stats.json, tables, report.html",
                     cmd_analyze, epilog="A simulated export to try it on, or to plan with: "
                                         "`lipsync analyze simulate -n 30 -o sim/` "
                                         "(see `lipsync analyze simulate --help`).")
    p.add_argument("export", help="study export: its folder of CSVs, the dashboard's study-export.zip, "
                                  "or a study's data folder (exported on the fly)")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--mode", choices=["vr", "desktop"],
                   help="only participants who rated in this mode (default: all, pooled, with a note)")
    p.add_argument("--adjust", choices=["holm", "fdr_bh"], help="correct correlation p-values")
    p.add_argument("--no-html", action="store_true", help="skip report.html")

    p = commands.add_verb(("analyze", "simulate"), "a simulated study export (tests, power planning)",
                          cmd_simulate)
    p.add_argument("-n", type=int, default=30, help="participants")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--effect", type=float, default=0.8, help="constraint method's gain, scale points")
    p.add_argument("-o", "--output", required=True)
