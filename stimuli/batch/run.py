"""Running a batch: which lines need work, sending them to a local process pool or a Dask
cluster, writing what comes back, and resuming.

Each line's result is keyed by the hash of everything it is made from (the kit's code, its
audio, tags, text and options, the character): ``OUT/<id>/result.json`` records the key, the
status, the files with their SHA-256 and the QA summary. A line whose result.json has its key
and whose files are intact is up to date and not sent again; a failed line is. Files are written
by this process only, each atomically, and result.json last, so an interrupted run (Ctrl-C,
kill -9, a dead worker) leaves finished lines finished and the rest to do: a rerun resumes.
At most ``2 x workers`` lines are in flight, so memory does not grow with the manifest.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from lipsync_core.errors import InputError
from lipsync_core.fileio import write_atomic
from stimuli.batch.line import Job, Result, process
from stimuli.batch.manifest import Line, read_manifest
from stimuli.batch.report import write_report
from stimuli.pipeline import code_sha, sha256_file, step_key

RESULT = "result.json"
FORMAT = "lipsync.batch-line"


@dataclass
class Outcome:
    """What happened to one line in this run."""

    line: Line
    status: str                   # "ok", "up to date", "failed"
    reason: str | None = None
    summary: dict = field(default_factory=dict)
    flags: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    seconds: float | None = None  # processing time in this run (None: not processed)
    peak_rss_mb: float | None = None


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def line_key(line: Line, defaults: dict, code: str) -> str:
    """The hash of everything a line's outputs are made from."""
    parts = {"code": code, "text": line.text, "language": line.language, "method": line.method,
             "velocity": line.velocity, "exports": line.exports, "min_confidence": line.min_confidence,
             "doubtful": line.doubtful, "pronunciations": defaults["pronunciations"],
             **{k: defaults[k] for k in ("velocity_mode", "fps", "engine", "voice", "size", "plots")}}
    for name in ("audio", "tags", "character"):
        path = getattr(line, name)
        parts[name] = sha256_file(path) if path else None
    if line.head:  # (absent for a line on the default head, so its key is as before)
        parts["head"] = line.head
    return step_key("line", parts)


def up_to_date(folder: Path, key: str) -> dict | None:
    """The line's recorded result when it has ``key``, succeeded, and its files are intact."""
    try:
        rec = json.loads((folder / RESULT).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if rec.get("format") != FORMAT or rec.get("key") != key or rec.get("status") != "ok":
        return None
    for name, digest in rec.get("files", {}).items():
        p = folder / name
        if not p.is_file() or p.stat().st_size != rec["sizes"][name] or sha256_file(p) != digest:
            return None
    return rec


def line_job(line: Line, defaults: dict) -> Job:
    """The picklable work for ``line`` under the run's ``defaults`` (its files read as bytes)."""
    return Job(id=line.id, text=line.text,
               audio=line.audio.read_bytes() if line.audio else None,
               audio_suffix=line.audio.suffix.lower() if line.audio else ".wav",
               audio_name=line.audio.name if line.audio else None,
               tags=line.tags.read_bytes() if line.tags else None,
               tags_suffix=line.tags.suffix.lower() if line.tags else ".json",
               language=line.language, method=line.method, velocity=line.velocity,
               velocity_mode=defaults["velocity_mode"], exports=line.exports, fps=float(defaults["fps"]),
               engine=defaults["engine"], voice=defaults["voice"], size=defaults["size"],
               plots=defaults["plots"], min_confidence=line.min_confidence,
               keep_doubtful=line.doubtful == "keep", pronunciations=defaults["pronunciations"],
               character=str(line.character) if line.character else None, head=line.head)


def _store(folder: Path, key: str, res: Result) -> None:
    """Write a line's files (atomically), drop what an earlier run left that this one did not
    make, then its result.json."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in res.files.items():
        write_atomic(folder / name, data)
    keep = set(res.files) | {RESULT}
    for p in folder.iterdir():
        if p.is_file() and p.name not in keep:
            p.unlink()  # stale outputs, and temp files of a write that was killed
    rec = {"format": FORMAT, "version": 1, "id": res.id, "key": key, "status": res.status,
           "reason": res.reason, "files": {n: _sha(d) for n, d in sorted(res.files.items())},
           "sizes": {n: len(d) for n, d in sorted(res.files.items())},
           "summary": res.summary, "flags": res.flags}
    write_atomic(folder / RESULT, json.dumps(rec, indent=1, sort_keys=True) + "\n")


def _die_with_parent(parent: int) -> None:
    """A worker's initializer: the worker ends when the batch that started it does, however
    that ends (SIGTERM, SIGHUP, even SIGKILL, which runs no clean-up in the parent). Linux is
    told to send SIGTERM when the parent dies; everywhere a watch thread sees the parent go."""
    import contextlib
    import signal
    import sys
    import threading
    import time

    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent:  # gone already, between the fork and the prctl
        os._exit(1)

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


class LocalPool:
    """A process pool that survives a worker killed mid-line: the pool is rebuilt and the lines
    it held are sent again (a line that kills its worker three times fails). Its workers never
    outlive the batch: an exception here (Ctrl-C, or SIGTERM/SIGHUP turned into one by the
    command) ends them, and a batch killed outright takes them along (`_die_with_parent`)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = self._new()

    def _new(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the client may hold threads (rich's progress), and fork copies locks
        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_die_with_parent, initargs=(os.getpid(),))

    def _end_workers(self) -> None:
        # The executor keeps its worker processes in `_processes` (CPython 3.8-3.13); shutdown
        # alone lets a busy worker finish its line first.
        for proc in list((getattr(self.pool, "_processes", None) or {}).values()):
            proc.terminate()

    def run(self, jobs: Iterator[Job]) -> Iterator[tuple[Job, Result]]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending: dict = {}
        tries: dict[str, int] = {}
        queue: list[Job] = []
        jobs = iter(jobs)
        exhausted = False
        try:
            while True:
                while len(pending) < 2 * self.workers and (queue or not exhausted):
                    if queue:
                        job = queue.pop()
                    else:
                        job = next(jobs, None)
                        if job is None:
                            exhausted = True
                            break
                    pending[self.pool.submit(process, job)] = job
                if not pending:
                    return
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                broken = False
                for fut in done:
                    job = pending.pop(fut)
                    try:
                        yield job, fut.result()
                    except BrokenProcessPool:
                        broken = True
                        tries[job.id] = tries.get(job.id, 0) + 1
                        if tries[job.id] >= 3:
                            yield job, Result(job.id, "failed", "its worker process died three times")
                        else:
                            queue.append(job)
                if broken:
                    queue.extend(pending.values())
                    pending.clear()
                    self.pool.shutdown(wait=False, cancel_futures=True)
                    self.pool = self._new()
        except BaseException:
            self._end_workers()
            raise
        finally:
            self.pool.shutdown(wait=False, cancel_futures=True)


class DaskPool:
    """The same lines on a Dask distributed cluster; results come back here to be written."""

    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise InputError("dask.distributed is not installed (pip install distributed)",
                             "--scheduler") from None
        try:
            self.client = Client(address, timeout=15)
        except OSError as e:
            raise InputError(f"cannot reach the Dask scheduler ({e})", "--scheduler") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def run(self, jobs: Iterator[Job]) -> Iterator[tuple[Job, Result]]:
        from distributed import as_completed

        jobs = iter(jobs)
        flight = as_completed()
        owner = {}

        def submit() -> bool:
            job = next(jobs, None)
            if job is None:
                return False
            key = f"lipsync-line-{job.id}-{os.urandom(4).hex()}"
            fut = self.client.submit(process, job, pure=False, key=key)
            owner[fut.key] = job
            flight.add(fut)
            return True

        for _ in range(2 * self.workers):
            if not submit():
                break
        try:
            for fut in flight:
                job = owner.pop(fut.key)
                try:
                    res = fut.result()
                except Exception as e:  # noqa: BLE001 - e.g. KilledWorker: that line fails
                    res = Result(job.id, "failed", f"{type(e).__name__}: {e}")
                fut.release()
                yield job, res
                submit()
        finally:
            self.client.close()


def run_batch(manifest: str | Path, out: str | Path, jobs: int | None = None, scheduler: str | None = None,
              force: bool = False, progress: Callable[..., None] | None = None) -> list[Outcome]:
    """Bring ``out`` up to date with ``manifest``: every line's outputs, then report.csv and
    report.html. Returns one `Outcome` per line, in manifest order."""
    lines, defaults, _ = read_manifest(manifest)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    code = code_sha()
    outcomes: dict[str, Outcome] = {}
    todo: list[tuple[Line, str]] = []
    for line in lines:
        if line.error:
            outcomes[line.id] = Outcome(line, "failed", line.error)
            continue
        key = line_key(line, defaults, code)
        rec = None if force else up_to_date(out / line.id, key)
        if rec:
            outcomes[line.id] = Outcome(line, "up to date", None, rec["summary"], rec["flags"],
                                        list(rec["files"]))
        else:
            todo.append((line, key))
    total = len(lines)
    failed = sum(o.status == "failed" for o in outcomes.values())
    done = len(outcomes)
    tick = progress or (lambda *a: None)
    tick(done, total, f"{failed} failed, {total - done} to do")
    keys = {line.id: key for line, key in todo}
    by_id = {line.id: line for line, _ in todo}
    pool = (DaskPool(scheduler) if scheduler else LocalPool(jobs or os.cpu_count() or 1)) if todo else None
    try:
        if pool:
            for job, res in pool.run(line_job(line, defaults) for line, _ in todo):
                _store(out / job.id, keys[job.id], res)
                outcomes[job.id] = Outcome(by_id[job.id], res.status, res.reason, res.summary, res.flags,
                                           sorted(res.files), res.seconds, res.peak_rss_mb)
                done += 1
                failed += res.status == "failed"
                tick(done, total, f"{failed} failed, {total - done} to do")
    finally:
        ordered = [outcomes[line.id] for line in lines if line.id in outcomes]
        write_report(out, ordered, total)
    return ordered
