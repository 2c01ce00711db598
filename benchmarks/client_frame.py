"""The study client's frame budget in headless Chromium (SwiftShader): builds a stimulus set
without videos, starts `lipsync study serve`, enrols two participants, answers their steps up
to the practice trial over the API, and runs benchmarks/client_frame.mjs (VR and desktop),
which prints the table.

    .venv/bin/python benchmarks/client_frame.py [SECONDS]
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from study_driver import answer_for  # noqa: E402

from study_app.sessions import Unit  # noqa: E402

TOKEN = "bench"


def call(port, method, path, token=None, body=None):
    headers = {"Content-Type": "application/json", "Authorization": f"Bearer {token}"}
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", method=method, headers=headers,
                                 data=None if body is None else json.dumps(body).encode())
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


def main() -> int:
    from stimuli.build import build_set

    seconds = sys.argv[1] if len(sys.argv) > 1 else "15"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        build_set(None, tmp / "stimuli", render=False)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        with open(tmp / "server.log", "w") as log:  # the child keeps its own descriptor
            proc = subprocess.Popen([Path(sys.executable).with_name("lipsync"), "study", "serve", "--stimuli",
                                     tmp / "stimuli", "--data", tmp / "data", "--port", str(port),
                                     "--experimenter-token", TOKEN], stdout=log, stderr=subprocess.STDOUT)
        try:
            for _ in range(200):
                try:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}/openapi.json", timeout=1)
                    break
                except OSError:
                    time.sleep(0.05)
            tokens = []
            for _ in range(2):
                t = call(port, "POST", "/api/participants", TOKEN, {})["token"]
                while (n := call(port, "GET", "/api/session/next", t))["kind"] != "trial":
                    u = Unit(n["unit"], n["kind"], n["payload"])
                    call(port, "POST", "/api/session/submit", t,
                         {"submission_id": f"{t[:8]}-{u.name}", "unit": u.name, "answer": answer_for(u)})
                tokens.append(t)
            return subprocess.call(["node", str(ROOT / "benchmarks" / "client_frame.mjs"),
                                    f"http://127.0.0.1:{port}", *tokens, seconds], cwd=ROOT)
        finally:
            proc.terminate()
            proc.wait()


if __name__ == "__main__":
    sys.exit(main())
