"""Analysis time for 30, 1,000 and 10,000 simulated participants (target: under 10 s for 10,000).

    .venv/bin/python benchmarks/analysis.py

Times the whole `lipsync analyze` job in-process: reading and validating the export, every
statistic, and writing stats.json, the tables and report.html.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would shadow the
# `analysis` package.
sys.path = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from analysis.load import load_export  # noqa: E402
from analysis.report import write_outputs  # noqa: E402
from analysis.run import analyze  # noqa: E402
from analysis.simulate import simulate_export  # noqa: E402


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="lipsync-analysis-"))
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
    return 0


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    sys.exit(main())
