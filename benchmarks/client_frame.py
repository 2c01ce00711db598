"""The study client's frame budget in headless Chromium (SwiftShader): builds a stimulus set
without videos, starts `lipsync study serve`, enrols two participants, answers their steps up
to the practice trial over the API, and runs benchmarks/client_frame.mjs (VR and desktop),
which prints the table.

    .venv/bin/python benchmarks/client_frame.py [SECONDS]
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from study_driver import answer_for  # noqa: E402
from study_server import TOKEN, Server  # noqa: E402

from study_app.sessions import Unit  # noqa: E402


def main() -> int:
    import argparse

    from stimuli.build import build_set

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seconds", nargs="?", default="15", help="seconds of frames to measure (default 15)")
    seconds = ap.parse_args().seconds
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        build_set(None, tmp / "stimuli", render=False)
        server = Server(tmp / "stimuli", tmp / "data").start()
        try:
            tokens = []
            for _ in range(2):
                t = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
                while (n := server.call("GET", "/api/session/next", t)[1])["kind"] != "trial":
                    u = Unit(n["unit"], n["kind"], n["payload"])
                    answer = {"submission_id": f"{t[:8]}-{u.name}", "unit": u.name, "answer": answer_for(u)}
                    server.call("POST", "/api/session/submit", t, answer)
                tokens.append(t)
            return subprocess.call(["node", str(ROOT / "benchmarks" / "client_frame.mjs"),
                                    f"http://127.0.0.1:{server.port}", *tokens, seconds], cwd=ROOT)
        finally:
            server.kill()


if __name__ == "__main__":
    sys.exit(main())
