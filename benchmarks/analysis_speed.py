"""Analysis time for 30, 1,000 and 10,000 simulated participants (target: under 10 s for 10,000),
the mixed and ordinal models alone (target: 30 participants in under 5 s), and power by
simulation (target: 6 sizes x 500 studies in under 2 min, over the cores).

    .venv/bin/python benchmarks/analysis_speed.py [--no-power]

Times the whole `lipsync analyze` job in-process: reading and validating the export, every
statistic (the models included), and writing stats.json, the tables and report.html.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from scratch import scratch_dir

from analysis.lmm import lmm, trial_points
from analysis.load import load_export
from analysis.models import models
from analysis.power import power_curve
from analysis.report import write_outputs
from analysis.run import analyze
from analysis.simulate import simulate_export


def models_and_power(tmp: Path, power: bool) -> None:
    import os

    print(f"\n{'participants':>12} {'models s':>9} {'of which mixed s':>16} {'ordinal s':>9}")
    for n in (30, 1000, 10000):
        data = load_export(tmp / f"e{n}")
        methods = sorted(data.ratings["method"].unique())
        t0 = time.perf_counter()
        out = models(data.ratings, methods)
        total = time.perf_counter() - t0
        fits = sum(1 for b in out.values() if "effects" in b["lmm"])

        t1 = time.perf_counter()
        trials, top = trial_points(data.ratings)
        for a in out:
            lmm(trials, a, methods, top)
        mixed = time.perf_counter() - t1
        print(f"{n:12d} {total:9.2f} {mixed:16.2f} {total - mixed:9.2f}   ({fits} mixed models fitted)")
    print("target: the models for 30 participants in under 5 s")
    if not power:
        return
    jobs = os.cpu_count() or 1
    t0 = time.perf_counter()
    r = power_curve([10, 20, 30, 40, 50, 60], 0.3, sims=500, jobs=jobs)
    secs = time.perf_counter() - t0
    print(f"\npower, effect 0.3 scale points, 3 phrases, 6 sizes x 500 studies, {jobs} processes: "
          f"{secs:.1f} s (target < 120 s)")
    print(f"{'participants':>12} {'t-test':>7} {'Wilcoxon':>8} {'mixed':>7}")
    for row in r["rows"]:
        print(f"{row['participants']:12d} {row['t_test']:7.3f} {row['wilcoxon']:8.3f} {row['lmm']:7.3f}")


def main(power: bool = True) -> int:
    tmp = scratch_dir("lipsync-analysis-")
    print(f"{'participants':>12} {'ratings used':>12} {'load s':>8} {'stats s':>8} {'write s':>8} "
          f"{'total s':>8}")
    for n in (30, 1000, 10000):
        folder = tmp / f"e{n}"
        simulate_export(folder, n=n, seed=1)
        t0 = time.perf_counter()
        data = load_export(folder)
        t1 = time.perf_counter()
        stats, tables = analyze(data)
        t2 = time.perf_counter()
        write_outputs(stats, tables, tmp / f"o{n}")
        t3 = time.perf_counter()
        rows = len(data.ratings)
        print(f"{n:12d} {rows:12d} {t1 - t0:8.2f} {t2 - t1:8.2f} {t3 - t2:8.2f} {t3 - t0:8.2f}")
    print("target: 10,000 participants in under 10 s")
    models_and_power(tmp, power)
    return 0


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-power", action="store_true", help="skip the power simulation")
    sys.exit(main(not ap.parse_args().no_power))
