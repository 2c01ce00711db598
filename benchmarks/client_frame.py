"""The study client's frame budget in headless Chromium (SwiftShader): builds a stimulus set
without videos, starts `lipsync study serve`, enrols two participants, answers their steps up
to the practice trial over the API, and runs benchmarks/client_frame.mjs (VR and desktop),
which prints the table: for the study's human head, then the cartoon head in the same run (with
the first frame after the page asks for the character). With --avatar, the same again on a
user's avatar: benchmarks/avatar.py's 50k-triangle skinned, textured ARKit head and torso
(20 MB), or FILE.

    .venv/bin/python benchmarks/client_frame.py [SECONDS] [--avatar [FILE]]
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from avatar import big_avatar  # noqa: E402
from study_driver import answer_for  # noqa: E402
from study_server import TOKEN, Server  # noqa: E402

from stimuli.build import build_set, default_spec_path  # noqa: E402
from study_app.sessions import Unit  # noqa: E402


def spec_with(character: Path | str, folder: Path) -> Path:
    """The paper's spec with ``character`` set to ``character`` (an avatar, or our head's kind)."""
    value = character if isinstance(character, str) else str(character.resolve())
    lines = [line for line in default_spec_path().read_text().splitlines()
             if not line.startswith("character")]
    at = next(i for i, line in enumerate(lines) if line.startswith("version"))
    lines.insert(at + 1, f'character = "{value}"')
    spec = folder / "spec.toml"
    spec.write_text("\n".join(lines) + "\n")
    return spec


def measure(spec: Path | None, folder: Path, seconds: str) -> int:
    build_set(spec, folder / "stimuli", render=False)
    server = Server(folder / "stimuli", folder / "data").start()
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


def main() -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seconds", nargs="?", default="15", help="seconds of frames to measure (default 15)")
    ap.add_argument("--avatar", nargs="?", const="big", help="also on an avatar (default: the 50k one)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print("the human head (the study's):", flush=True)
        rc = measure(None, tmp / "head", args.seconds)
        print("\nthe cartoon head:", flush=True)
        (tmp / "cartoon").mkdir()
        rc = rc or measure(spec_with("cartoon", tmp / "cartoon"), tmp / "cartoon", args.seconds)
        if args.avatar:
            avatar = Path(args.avatar)
            if args.avatar == "big":
                avatar = tmp / "avatar.glb"
                big_avatar(avatar)
            print(f"\nthe avatar {avatar.name} ({avatar.stat().st_size / 1e6:.1f} MB):", flush=True)
            (tmp / "avatar").mkdir()
            rc = rc or measure(spec_with(avatar, tmp / "avatar"), tmp / "avatar", args.seconds)
        return rc


if __name__ == "__main__":
    sys.exit(main())
