"""lipsync batch throughput: lines per second and real-time factor with 1 and 2 local jobs and on a
Dask cluster of 1 and 2 workers on this machine, the scaling 1 -> 2 (targets: >= 1.8x locally,
>= 1.7x on Dask), peak memory per worker, and a rerun with nothing changed (target: < 2 s for
1,000 lines).

    .venv/bin/python benchmarks/batch.py [--lines 1000] [--no-dask]

The lines are espeak-ng speech of benchmarks/sentences.txt between 1 and 8 s, at four speeds,
aligned back by each run (exports: clip). Every run starts from an empty output folder.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

from scratch import scratch_dir

from lipsync_core.speech.audio import write_wav
from lipsync_core.speech.tts import say
from stimuli.batch.run import run_batch

HERE = Path(__file__).resolve().parent


def make_lines(folder: Path, n: int) -> tuple[Path, float]:
    """``n`` lines of 1-8 s: the manifest and the total audio seconds."""
    texts = [s.strip() for s in (HERE / "sentences.txt").read_text().splitlines()
             if s.strip() and not s.startswith("#")]
    takes = []
    for speed in (130, 160, 190, 220):
        for t in texts:
            sp = say(t, rate=speed)
            dur = len(sp.audio) / sp.sample_rate
            if 1.0 <= dur <= 8.0:
                takes.append((t, sp, dur))
    rows, total = ["id,text,audio,exports"], 0.0
    for i in range(n):
        text, sp, dur = takes[i % len(takes)]
        wav = folder / "audio" / f"l{i:05d}.wav"
        wav.parent.mkdir(parents=True, exist_ok=True)
        write_wav(wav, sp.audio, sp.sample_rate)
        rows.append(f'l{i:05d},"{text}",{wav},clip')
        total += dur
    m = folder / "lines.csv"
    m.write_text("\n".join(rows) + "\n")
    return m, total


def timed(manifest: Path, out: Path, **kw) -> tuple[float, list]:
    t0 = time.perf_counter()
    outcomes = run_batch(manifest, out, **kw)
    return time.perf_counter() - t0, outcomes


def dask_cluster(workers: int):
    port = socket.socket()
    port.bind(("127.0.0.1", 0))
    p = port.getsockname()[1]
    port.close()
    dask = str(Path(sys.executable).parent / "dask")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(p), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    time.sleep(2)
    for _ in range(workers):
        procs.append(subprocess.Popen([dask, "worker", f"tcp://127.0.0.1:{p}", "--nthreads", "1",
                                       "--no-dashboard", "--host", "127.0.0.1"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    from distributed import Client

    with Client(f"tcp://127.0.0.1:{p}", timeout=30) as c:
        c.wait_for_workers(workers, timeout=120)
    return f"tcp://127.0.0.1:{p}", procs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1000)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--local", default="1,2", help="local job counts to run (default 1,2)")
    args = ap.parse_args()
    tmp = scratch_dir("lipsync-bench-batch-")
    manifest, audio = make_lines(tmp, args.lines)
    print(f"{args.lines} lines, {audio / 60:.1f} min of speech")
    print(f"{'run':16} {'seconds':>8} {'lines/s':>8} {'RTF':>7} {'peak MB/worker':>15} {'failed':>6}")
    results, outcomes_of = {}, {}
    runs = [(f"local, {j} job{'s' if j > 1 else ''}", {"jobs": j}) for j in map(int, args.local.split(","))]
    if not args.no_dask:
        runs += [("dask, 1 worker", {"workers": 1}), ("dask, 2 workers", {"workers": 2})]
    for name, kw in runs:
        procs = []
        if "workers" in kw:
            address, procs = dask_cluster(kw.pop("workers"))
            kw["scheduler"] = address
        try:
            secs, outcomes = timed(manifest, tmp / name.replace(" ", "").replace(",", "_"), **kw)
        finally:
            for p in procs:
                p.terminate()
        peak = max((o.peak_rss_mb or 0) for o in outcomes)
        failed = sum(o.status == "failed" for o in outcomes)
        results[name] = secs
        outcomes_of[name] = outcomes
        print(f"{name:16} {secs:8.1f} {args.lines / secs:8.2f} {secs / audio:7.3f} {peak:15.0f} {failed:6d}")
    if {"local, 1 job", "local, 2 jobs"} <= set(results):
        ratio = results["local, 1 job"] / results["local, 2 jobs"]
        print(f"scaling 1 -> 2 local: {ratio:.2f}x (target >= 1.8)")
    if "dask, 2 workers" in results:
        print(f"scaling 1 -> 2 Dask:  {results['dask, 1 worker'] / results['dask, 2 workers']:.2f}x "
              "(target >= 1.7)")
    # A rerun with nothing changed: the lines that succeeded (a failed line is always redone)
    name, last = next(reversed(outcomes_of.items()))
    ok = {o.line.id for o in last if o.status == "ok"}
    rows = manifest.read_text().splitlines()
    ok_manifest = tmp / "ok.csv"
    ok_manifest.write_text("\n".join([rows[0]] + [r for r in rows[1:] if r.split(",")[0] in ok]) + "\n")
    t0 = time.perf_counter()
    out = tmp / name.replace(" ", "").replace(",", "_")
    lipsync = str(Path(sys.executable).parent / "lipsync")
    r = subprocess.run([lipsync, "batch", str(ok_manifest), "-o", str(out), "-q"],
                       capture_output=True, text=True)
    rerun = time.perf_counter() - t0
    print(f"rerun of the {len(ok)} lines that succeeded, nothing changed (the whole command): {rerun:.2f} s "
          f"(target < 2 s for 1,000); {r.stderr.strip().splitlines()[0] if r.stderr.strip() else ''}")
    failed = [o for o in last if o.status == "failed"]
    if failed:
        print(f"failed lines ({len(failed)}), first reasons: " + "; ".join(
            f"{o.line.id}: {o.reason}" for o in failed[:3]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
