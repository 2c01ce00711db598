"""Solve time per method for 1 s to 1 h of speech (~12 tags/s), against openfacefx in the same run.

    make bench            # or: .venv/bin/python benchmarks/solver.py [--quick] [--against REV]

Each method is timed on the same synthetic phone timing (CMU phonemes, 40-130 ms each, a pause
every ~2.5 s); openfacefx gets that timing as a Praat TextGrid, like `openfacefx mfa --textgrid`,
and its curve generation (`generate_from_alignment`, 60 fps) is timed in-process, as is ours
(`animate`): parsing is excluded on both sides. One thread; the best of several runs.

The process loads numba first (`lipsync_core.jit.preload`), as the kit's long-running processes
do (stimulus build, editor, batch); the column "contact 5/s, Python" is the same solve with every
kernel run as Python, what a one-off `lipsync animate` on a short line gets. ``--against REV``
times the solver of an earlier commit (its `lipsync_core` from git, in a subprocess, length by
length between ours) at velocity off and at the paper's pass, and prints our ratios to it.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import random  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from scratch import scratch_dir  # noqa: E402

from lipsync_core.methods import SolverOptions, animate  # noqa: E402
from lipsync_core.tags import TagTrack, build_track  # noqa: E402
from lipsync_core.visemes import CMU_PHONEMES  # noqa: E402

LENGTHS = [("1 s", 1), ("10 s", 10), ("1 min", 60), ("10 min", 600), ("1 h", 3600)]


def synthetic_phones(seconds: float, seed: int = 0) -> list[tuple[float, float, str]]:
    """(start, end, phoneme) intervals, ~12 a second, with 'sil' pauses."""
    rng = random.Random(seed)
    t, out, next_pause = 0.0, [], rng.uniform(1.5, 3.5)
    out.append((0.0, 0.15, "sil"))
    t = 0.15
    while t < seconds:
        if t >= next_pause:
            d, ph = rng.uniform(0.2, 0.5), "sil"
            next_pause = t + rng.uniform(1.5, 3.5)
        else:
            d, ph = rng.uniform(0.04, 0.13), rng.choice(CMU_PHONEMES)
        out.append((t, t + d, ph))
        t += d
    return out


def to_tags(phones) -> TagTrack:
    return build_track([{"time": round(s, 6), "phoneme": ph, "end": round(e, 6)}
                        for s, e, ph in phones], round(phones[-1][1], 6))


def to_textgrid(phones) -> str:
    end = phones[-1][1]
    lines = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "", "xmin = 0",
             f"xmax = {end:.6f}", "tiers? <exists>", "size = 1", "item []:", "    item [1]:",
             '        class = "IntervalTier"', '        name = "phones"', "        xmin = 0",
             f"        xmax = {end:.6f}", f"        intervals: size = {len(phones)}"]
    for i, (s, e, ph) in enumerate(phones, 1):
        label = "" if ph == "sil" else ph
        lines += [f"        intervals [{i}]:", f"            xmin = {s:.6f}",
                  f"            xmax = {e:.6f}", f'            text = "{label}"']
    return "\n".join(lines) + "\n"


#: A peer run projected to take longer than this (s) is skipped and its projection printed.
PEER_LIMIT_S = 90.0


def _projected(rows: list[dict], name: str, n: int) -> float:
    """Time at n tags extrapolated from the growth exponent of the last two measured rows."""
    done = [r for r in rows if r.get(name)]
    if len(done) < 2:
        return 0.0
    a, b = done[-2], done[-1]
    k = math.log(b[name] / a[name]) / math.log(b["tags"] / a["tags"])
    return b[name] * (n / b["tags"]) ** max(k, 1.0)


def best_time(fn, budget: float = 1.0, min_runs: int = 3, max_runs: int = 50) -> float:
    times = []
    start = time.perf_counter()
    while len(times) < min_runs or (time.perf_counter() - start < budget and len(times) < max_runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _check_peer_cli(tmp: Path) -> None:
    """Run the peer's own command once on the 10 s TextGrid, to show the in-process timing measures
    the same job its users run (`openfacefx mfa --textgrid`)."""
    exe = Path(sys.executable).with_name("openfacefx")
    tg = tmp / "10.TextGrid"
    out = tmp / "10.openfacefx.json"
    t0 = time.perf_counter()
    r = subprocess.run([str(exe), "mfa", "--textgrid", str(tg), "-o", str(out)],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    state = "ok" if r.returncode == 0 and out.exists() else f"failed ({r.stderr.strip()[:120]})"
    print(f"  openfacefx mfa --textgrid (10 s line, whole command incl. start-up): {state}, "
          f"{wall:.2f} s", file=sys.stderr)


#: The solver of another commit, timed in its own process: (name, options) as that commit's
#: SolverOptions takes them (velocity off; the paper's pass, the stimulus set's setting then).
AGAINST = [("off", {}), ("paper 5/s", {"max_velocity": 5.0, "velocity_mode": "paper"})]


def _worker() -> int:
    """--worker: time `AGAINST` on the phones read from stdin (JSON), print JSON times (s)."""
    import json

    phones = json.load(sys.stdin)
    tags = to_tags(phones)
    budget = 1.0 if phones[-1][1] <= 600 else 0.0
    out = {}
    for name, kw in AGAINST:
        opts = SolverOptions(**kw)
        out[name] = best_time(lambda o=opts: animate(tags, "constraint", options=o), budget,
                              min_runs=3)
    print(json.dumps(out))
    return 0


def _extract(rev: str) -> Path:
    """The package `lipsync_core` as commit ``rev`` has it, in a temporary folder."""
    repo = Path(__file__).resolve().parent.parent
    dest = scratch_dir("lipsync-against-")
    archive = subprocess.run(["git", "-C", str(repo), "archive", rev, "lipsync_core"],
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def _time_against(src: Path, phones) -> dict:
    import json

    env = dict(os.environ, PYTHONPATH=str(src))
    r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker"], env=env,
                       input=json.dumps(phones), capture_output=True, text=True, check=True)
    return json.loads(r.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="stop at 10 min of speech")
    ap.add_argument("--against", metavar="REV",
                    help="also time this commit's solver (e.g. the one an issue was measured on)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return _worker()
    # lazy: the older commits that --against runs lack these modules
    from lipsync_core import jit
    from lipsync_core.expressive import animate_expressive

    jit.preload()
    against = _extract(args.against) if args.against else None
    try:
        from openfacefx.alignment import load_mfa_textgrid
        from openfacefx.pipeline import generate_from_alignment
    except ImportError:
        load_mfa_textgrid = generate_from_alignment = None
        print("openfacefx not installed: peer column left empty", file=sys.stderr)

    methods = {
        "constraint": SolverOptions(),                      # held over each sound's span
        "constraint instants": SolverOptions(spans=False),  # the paper's reading
        "constraint v=5 contact": SolverOptions(max_velocity=5.0),
        "constraint v=5 paper": SolverOptions(max_velocity=5.0, velocity_mode="paper"),
        "constraint v=5 strict": SolverOptions(max_velocity=5.0, velocity_mode="strict"),
        "baseline": SolverOptions(),
        "dominance": SolverOptions(),
    }
    lengths = LENGTHS[:4] if args.quick else LENGTHS
    rows = []
    tmp = scratch_dir("lipsync-bench-")
    for label, seconds in lengths:
        phones = synthetic_phones(seconds)
        tags = to_tags(phones)
        row = {"length": label, "tags": len(tags.tags)}
        budget = 1.0 if seconds <= 600 else 0.0
        for name, opts in methods.items():
            method = name.split()[0]
            row[name] = best_time(lambda m=method, o=opts, t=tags: animate(t, m, options=o), budget,
                                  min_runs=3)
        row["constraint+expressive"] = best_time(lambda t=tags: animate_expressive(t), budget,
                                                 min_runs=3)
        jit.ENABLED = False
        row["contact python"] = best_time(lambda t=tags: animate(t, "constraint",
                                                                 options=methods["constraint v=5 contact"]),
                                          budget, min_runs=3)
        jit.ENABLED = True
        if against is not None:
            row["against"] = _time_against(against, phones)
        projected = _projected(rows, "openfacefx", len(tags.tags))
        if generate_from_alignment is not None and projected > PEER_LIMIT_S:
            row["openfacefx"] = None
            row["openfacefx_projected"] = projected
        elif generate_from_alignment is not None:
            tg = tmp / f"{seconds}.TextGrid"
            tg.write_text(to_textgrid(phones))
            segs = load_mfa_textgrid(str(tg))
            row["openfacefx"] = best_time(lambda s=segs: generate_from_alignment(s, fps=60.0), budget,
                                          min_runs=3)
        rows.append(row)
        print(f"  {label}: done", file=sys.stderr)

    if generate_from_alignment is not None:
        _check_peer_cli(tmp)

    names = list(methods) + ["constraint+expressive"] + (["openfacefx"] if generate_from_alignment else [])
    head = f"{'speech':>7} {'tags':>6} " + " ".join(f"{n:>21}" for n in names)
    if generate_from_alignment:
        head += f" {'openfacefx/constraint':>22}"
    print("\nSolve time (ms, best of runs, one thread)")
    print(head)
    for r in rows:
        cells = []
        for n in names:
            if r.get(n) is not None:
                cells.append(f"{r[n] * 1e3:21.2f}")
            else:
                cells.append(f"{'~%.0f (projected)' % (r[n + '_projected'] * 1e3):>21}")
        line = f"{r['length']:>7} {r['tags']:>6} " + " ".join(cells)
        if generate_from_alignment:
            peer = r["openfacefx"] or r["openfacefx_projected"]
            line += f" {peer / r['constraint']:21.1f}x" + ("" if r["openfacefx"] else " (projected)")
        print(line)
    print("\n(contact 5/s with every kernel as Python, what a one-off command on a short line "
          "runs: " + ", ".join(f"{r['length']} {r['contact python'] * 1e3:.2f} ms" for r in rows)
          + ")")
    if against is not None:
        print(f"\nAgainst {args.against} (its solver in its own process, same phones; ms, ours / "
              "its)")
        print("| speech | its velocity off | ours (spans) | ratio | its paper 5/s | ours paper 5/s "
              "| ratio | ours contact 5/s | ratio to its paper 5/s |")
        print("|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            a = r["against"]
            print(f"| {r['length']} | {a['off'] * 1e3:.2f} | {r['constraint'] * 1e3:.2f} | "
                  f"{r['constraint'] / a['off']:.2f}x | {a['paper 5/s'] * 1e3:.2f} | "
                  f"{r['constraint v=5 paper'] * 1e3:.2f} | "
                  f"{r['constraint v=5 paper'] / a['paper 5/s']:.2f}x | "
                  f"{r['constraint v=5 contact'] * 1e3:.2f} | "
                  f"{r['constraint v=5 contact'] / a['paper 5/s']:.2f}x |")
    if any(r.get("openfacefx") is None for r in rows):
        print(f"  (openfacefx runs projected past {PEER_LIMIT_S:.0f} s are skipped; the projection "
              "uses its growth exponent between the two previous lengths)")

    print("\nGrowth (time ratio / tag ratio between successive lengths; linear = 1.0, target <= 1.2)")
    for a, b in zip(rows, rows[1:], strict=False):
        ratios = "  ".join(f"{n}: {(b[n] / a[n]) / (b['tags'] / a['tags']):.2f}"
                           for n in names if a.get(n) and b.get(n))
        print(f"  {a['length']:>6} -> {b['length']:<6} {ratios}")

    by_len = {r["length"]: r for r in rows}
    print("\nTargets")
    print(f"  10 s line re-solved (constraint, v=5 paper): "
          f"{by_len['10 s']['constraint v=5 paper'] * 1e3:.2f} ms (target < 5 ms); contact mode "
          f"{by_len['10 s']['constraint v=5 contact'] * 1e3:.2f} ms")
    for r in rows:
        print(f"  {r['length']:>6}: the expressive layer on (no audio: blinks, gaze, drift) "
              f"{r['constraint+expressive'] / r['constraint']:.2f}x the solve without it "
              "(target <= 2x)")
    for r in rows:
        contact = r["constraint v=5 contact"] / r["constraint v=5 paper"]
        print(f"  {r['length']:>6}: spans / instants {r['constraint'] / r['constraint instants']:.2f}x "
              f"(target <= 2x), contact / paper pass {contact:.1f}x")
    if "1 h" in by_len:
        print(f"  1 h of speech (constraint, v=5 paper): "
              f"{by_len['1 h']['constraint v=5 paper']:.2f} s (target < 10 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
