"""Answers per second and submit latency of the study server with durability on, 1 to 200
concurrent participants on loopback (target: 200 at once with p99 under 100 ms, nothing lost).

    .venv/bin/python benchmarks/study_load.py

Builds a stimulus set without videos, starts `lipsync study serve` as a real process, and runs
each participant's whole session (what-next + submit per step) in its own thread, twice:
closed loop (the next request the moment the last is answered: a stress test, latency there is
participants / throughput) and paced (a participant answers a step every `THINK` seconds, still
far faster than a person rating a trial, about every 30 s). The client shares the two cores.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import threading
import time
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scratch import scratch_dir

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from study_driver import answer_for  # noqa: E402

from stimuli.build import build_set

TOKEN = "bench"
THINK = 1.0  # s between a paced participant's steps


class U:
    def __init__(self, d):
        self.kind, self.payload, self.name = d["kind"], d["payload"], d["unit"]


def call(port, method, path, token=None, body=None):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", method=method,
                                 data=None if body is None else json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json",
                                          **({"Authorization": f"Bearer {token}"} if token else {})})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def main() -> int:
    tmp = scratch_dir("lipsync-load-")
    build_set(None, tmp / "stimuli", render=False)
    exe = Path(sys.executable).with_name("lipsync")
    print(f"{'mode':>8} {'participants':>12} {'answers':>8} {'answers/s':>10} {'p50 ms':>8} {'p99 ms':>8} "
          f"{'lost':>5} {'enrol p50':>10} {'enrol p99':>10}")
    for mode, n in [("closed", k) for k in (1, 10, 50, 100, 200)] + [("paced", k) for k in (50, 200)]:
        think = THINK if mode == "paced" else 0.0
        data = tmp / f"data-{mode}-{n}"
        port = 18700 + n + (300 if mode == "paced" else 0)
        proc = subprocess.Popen([exe, "study", "serve", "--stimuli", tmp / "stimuli", "--data", data,
                                 "--port", str(port), "--experimenter-token", TOKEN],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(200):
            try:
                call(port, "GET", "/openapi.json")
                break
            except OSError:
                time.sleep(0.05)
        enrol_lat = []

        def enrol(enrol_lat=enrol_lat, port=port):
            t0 = time.perf_counter()
            token = call(port, "POST", "/api/participants", TOKEN, {})["token"]
            enrol_lat.append(time.perf_counter() - t0)
            return token

        tokens = [enrol() for _ in range(n)]
        lat, lock, acked = [], threading.Lock(), [0]
        running = threading.Event()

        def session(token, port=port, lat=lat, lock=lock, acked=acked, think=think):
            time.sleep(think * (hash(token) % 1000) / 1000)  # spread the starts
            while (nxt := call(port, "GET", "/api/session/next", token))["kind"] != "done":
                if nxt["kind"] == "trial":  # the client's play event, which the protocol requires
                    call(port, "POST", "/api/session/events", token, {
                        "batch_id": f"{token[:12]}{nxt['unit']}", "unit": nxt["unit"],
                        "items": [{"kind": "play", "t": 0.0}]})
                body = {"submission_id": f"{token[:12]}{nxt['unit']}", "unit": nxt["unit"],
                        "answer": answer_for(U(nxt))}
                t0 = time.perf_counter()
                call(port, "POST", "/api/session/submit", token, body)
                dt = time.perf_counter() - t0
                with lock:
                    lat.append(dt)
                    acked[0] += 1
                time.sleep(think)

        def late_enrolments(running=running, enrol=enrol):  # the experimenter enrols more meanwhile
            while not running.is_set():
                enrol()
                time.sleep(0.1)

        t0 = time.perf_counter()
        extra = threading.Thread(target=late_enrolments)
        extra.start()
        with ThreadPoolExecutor(n) as pool:
            list(pool.map(session, tokens))
        running.set()
        extra.join()
        wall = time.perf_counter() - t0
        proc.kill()
        proc.wait()
        db = sqlite3.connect(data / "study.sqlite")
        stored = db.execute("SELECT COUNT(*) FROM submissions").fetchone()[0]
        ms = np.array(lat) * 1000
        p50, p99 = np.percentile(ms, 50), np.percentile(ms, 99)
        e50, e99 = np.percentile(np.array(enrol_lat) * 1000, [50, 99])
        print(f"{mode:>8} {n:12d} {acked[0]:8d} {acked[0] / wall:10.1f} {p50:8.1f} {p99:8.1f} "
              f"{acked[0] - stored:5d} {e50:10.1f} {e99:10.1f}")
    print("target: 200 participants at once, p99 under 100 ms, 0 lost (durability on: WAL, "
          f"synchronous=FULL); paced = one step per participant every {THINK:g} s; enrol: the "
          "experimenter's calls (ms), before the run and every 0.1 s during it")
    return 0


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    sys.exit(main())
