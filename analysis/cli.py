"""The analysis part's commands: a study export -> the paper's statistics and report, and
simulated exports. Found by ``lipsync`` through the ``lipsync.commands`` entry point."""

from __future__ import annotations

import sys

from lipsync_core.errors import InputError

TITLE = "analysis: the study export -> statistics, tables, report"
ORDER = 40


def _sd(summary: dict) -> str:
    """The SD as a person reads it: none for one participant (n - 1 = 0), not "nan"."""
    sd = summary.get("sd")
    if sd is None or sd != sd:
        return f"SD undefined with n = {summary.get('n', 1)}"
    return f"SD {sd:.2f}"


def cmd_analyze(args) -> int:
    from analysis.load import filter_mode, load_export  # off start-up: 1944 ms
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
          + ", ".join(f"{m} {r[m]['overall']['mean']:.2f}% ({_sd(r[m]['overall'])})"
                      for m in stats["methods"]) + f"; wrote {args.output}/stats.json, report.html")
    for e in stats["participants"]["excluded"] + stats["flags"]:
        print(f"  excluded {e['participant_id']} ({e['scope']}): {e['reason']}", file=sys.stderr)
    for note in stats["notes"]:
        print(f"  note: {note}", file=sys.stderr)
    return 0


def cmd_simulate(args) -> int:
    from analysis.simulate import simulate_export  # off start-up: 327 ms

    if args.n < 2:
        raise InputError("need at least 2 participants", "-n")
    simulate_export(args.output, args.n, args.seed, args.effect)
    print(f"wrote a simulated export of {args.n} participants to {args.output}/")
    return 0


def cmd_power(args) -> int:
    import os

    from analysis.power import TESTS, parse_sizes, power_curve  # off start-up: 1836 ms
    from analysis.power_report import LABELS, write_power
    from lipsync_core.cliargs import progress

    sizes = parse_sizes(args.participants)
    if args.phrases < 1:
        raise InputError(f"expected at least 1 phrase, got {args.phrases}", "--phrases")
    if args.icc is not None and not 0 < args.icc < 1:
        raise InputError(f"expected an ICC between 0 and 1 (exclusive), got {args.icc}", "--icc")
    if args.sims < 10:
        raise InputError(f"expected at least 10 simulations per size, got {args.sims}", "--sims")
    if not 0 < args.alpha < 1:
        raise InputError(f"expected alpha between 0 and 1, got {args.alpha}", "--alpha")
    jobs = args.jobs or os.cpu_count() or 1
    with progress("power") as bar:
        result = power_curve(sizes, args.effect, args.phrases, args.icc, args.sims, args.seed,
                             args.alpha, jobs, progress=bar)
    write_power(result, args.output)
    print(f"power for an effect of {args.effect:g} scale points (d_z about {result['implied_dz']:.2f}), "
          f"{args.phrases} phrases, ICC {result['model']['icc']:.2f}, alpha {args.alpha:g}, "
          f"{args.sims} studies per size:")
    print(f"{'participants':>12} " + " ".join(f"{LABELS[t]:>21}" for t in TESTS))
    for r in result["rows"]:
        print(f"{r['participants']:12d} " + " ".join(f"{r[t]:21.3f}" for t in TESTS))
    for t in TESTS:
        s = result["smallest_n"][t]
        print(f"  {LABELS[t]}: 80% at n = {s['0.8'] or 'beyond ' + str(sizes[-1])}, "
              f"90% at n = {s['0.9'] or 'beyond ' + str(sizes[-1])}")
    print(f"wrote {args.output}/power.json, power.csv, power.png")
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

    p = commands.add_verb(("analyze", "power"), "participants needed: power by simulation, table and plot",
                          cmd_power)
    p.add_argument("--effect", type=float, required=True,
                   help="the constraint method's mean gain in scale points of the 7-point scale")
    p.add_argument("--phrases", type=int, default=3, help="phrases each participant rates (default 3)")
    p.add_argument("--participants", default="10..60",
                   help="sizes: N1..N2 (six from N1 to N2), N1..N2:STEP or N1,N2,... (default 10..60)")
    p.add_argument("--icc", type=float, help="share of a single rating's variance that is the participant's "
                                             "own standard (default 0.57, as analyze simulate)")
    p.add_argument("--sims", type=int, default=500, help="simulated studies per size (default 500)")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, help="worker processes (default: the cores)")
    p.add_argument("-o", "--output", required=True, help="folder for power.json, power.csv, power.png")
