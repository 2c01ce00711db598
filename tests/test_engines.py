"""Exports read back by a real engine (issue #46): Godot 3.2.3 (Debian's godot3-server,
headless) plays an exported Animation resource and its blend shapes' values are compared with the
clip's own evaluation (lipsync_core.rig's weights)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lipsync_core import rig
from lipsync_core.clip import read_clip
from stimuli.exporters import export

ROOT = Path(__file__).resolve().parent.parent
GODOT3 = shutil.which("godot3-server")
SENTENCES = [s for s in (ROOT / "benchmarks" / "sentences.txt").read_text().splitlines()
             if s and not s.startswith("#")]


@pytest.fixture(scope="module")
def speech_clip(tmp_path_factory):
    """Some ten sentences of speech (espeak-ng's exact timing) by the paper's method, with a
    velocity limit, so every articulator moves and the seal's press and the tuck's lift occur."""
    out = tmp_path_factory.mktemp("speech")
    lipsync = [str(ROOT / ".venv" / "bin" / "python"), "-m", "lipsync_core"]
    subprocess.run([*lipsync, "say", " ".join(SENTENCES[:10]), "-o", str(out / "a.wav"),
                    "--tags", str(out / "a.tags")], check=True, capture_output=True)
    subprocess.run([*lipsync, "animate", str(out / "a.tags"), "--max-velocity", "8", "-q",
                    "-o", str(out / "a.clip")], check=True, capture_output=True)
    return read_clip(out / "a.clip")


def godot3_values(project: Path, anim: str, targets: list[str], times: np.ndarray) -> list[dict]:
    env = {"LIPSYNC_ANIM": f"res://{anim}", "LIPSYNC_TARGETS": ",".join(targets),
           "LIPSYNC_TIMES": ",".join(f"{t:.6f}" for t in times), "PATH": "/usr/bin:/bin", "HOME": str(project)}
    r = subprocess.run([GODOT3, "--path", str(project), "-s", str(ROOT / "tests" / "godot" / "play.gd")],
                       capture_output=True, text=True, env=env, timeout=120)
    line = next((x for x in r.stdout.splitlines() if x.startswith("WEIGHTS ")), None)
    assert r.returncode == 0 and line, r.stdout[-2000:] + r.stderr[-2000:]
    return json.loads(line[len("WEIGHTS "):])


@pytest.mark.skipif(GODOT3 is None, reason="godot3-server is not installed (make installs it when root)")
def test_godot3_plays_the_clip_as_the_rig_weighs_it(speech_clip, tmp_path):
    (tmp_path / "project.godot").write_text("config_version=4\n")
    export("godot3-tres", speech_clip, tmp_path / "speech.godot3.tres", node="face")
    times = np.round(np.sort(np.random.default_rng(0).uniform(0, speech_clip.duration, 400)), 6)
    want = rig.blendshape_weights(speech_clip.evaluate(times))
    targets = [b for b in rig.BLENDSHAPES if np.any(want[b] > 0)]
    got = godot3_values(tmp_path, "speech.godot3.tres", targets, times)
    worst = {}
    for b in targets:
        values = np.array([row[b] for row in got], dtype=float)
        worst[b] = float(np.abs(values - want[b]).max())
    # Godot's bezier tracks find a key's curve parameter by bisection: 1e-4 at worst here
    assert max(worst.values()) < 1e-3, worst
    assert {"mouth_press", "lower_lip_lift", "jaw_down", "tongue_up"} <= set(targets)


@pytest.mark.skipif(GODOT3 is None, reason="godot3-server is not installed")
def test_godot3_sees_a_wrong_track_path(speech_clip, tmp_path):
    """The check can fail: the same animation aimed at a node that is not there moves nothing."""
    (tmp_path / "project.godot").write_text("config_version=4\n")
    export("godot3-tres", speech_clip, tmp_path / "wrong.godot3.tres", node="head/face")
    times = np.array([speech_clip.duration / 2])
    want = rig.blendshape_weights(speech_clip.evaluate(times))
    got = godot3_values(tmp_path, "wrong.godot3.tres", ["jaw_down"], times)
    assert want["jaw_down"][0] > 0.05 and got[0]["jaw_down"] == 0
