"""`lipsync edit` end to end: a real editor server on a 10 s line, headless Chromium drags a tag,
the curve changes at its new time, undo restores it, redo and save write the file atomically
with a backup; a malformed tags file shows its error on the page. Re-solve + redraw per edit is
measured in the page and printed."""

import json
import os
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from study_server import free_port, wait_until_up

from stimuli.validate import validate_gltf

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts" / "e2e"
LIPSYNC = Path(sys.executable).with_name("lipsync")
TEXT = ("The quick brown fox jumps over the lazy dog while seven wizards quietly box "
        "jackdaws, and every morning the baker sells warm bread to the people of the village.")


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    d = tmp_path_factory.mktemp("edit")
    subprocess.run([LIPSYNC, "say", TEXT, "-o", d / "line.wav", "--tags", d / "line.tags.json"], check=True)
    return d


class Editor:
    def __init__(self, audio, tags):
        self.port = free_port()
        self.log = Path(tags).with_suffix(".log")
        with open(self.log, "w") as log:
            self.proc = subprocess.Popen([LIPSYNC, "edit", audio, "--tags", tags, "--port", str(self.port)],
                                         stdout=log, stderr=subprocess.STDOUT)
        wait_until_up(f"http://127.0.0.1:{self.port}/api/edit/state", self.log)

    def drive(self, *flags) -> dict:
        r = subprocess.run(["node", ROOT / "tests" / "e2e" / "editor.mjs", f"http://127.0.0.1:{self.port}",
                            ARTIFACTS, *flags], capture_output=True, text=True, timeout=300, cwd=ROOT,
                           env={**os.environ})
        assert r.returncode == 0, r.stderr[-3000:]
        return json.loads(r.stdout.strip().splitlines()[-1])

    def stop(self):
        self.proc.terminate()
        self.proc.wait()


def test_drag_undo_redo_save(line):
    tags = line / "line.tags.json"
    original = json.loads(tags.read_text())
    assert original["duration"] > 8.0, "the timing check wants a line of about 10 s"
    ed = Editor(line / "line.wav", tags)
    try:
        out = ed.drive()
    finally:
        ed.stop()
    assert out["errors"] == []
    moved_to = out["newTime"]
    # The drag moved exactly that tag by 60 px worth of time (and nothing else); the curve
    # changed there.
    assert abs(out["movedSelected"] - moved_to) < 0.01
    assert f"@ {out['movedSelected']:.3f} s" in out["movedPanel"], out["movedPanel"]  # the panel follows
    lap = out["overlap"]
    assert lap is not None and lap["length"] > 0.02, lap  # a phone that could overlap, moved
    assert lap["time"] < lap["end"] <= lap["next"] + 1e-9, lap  # ...ends at the next tag, not past it
    assert sorted(set(out["moved"]) ^ set(out["undone"])) == sorted([out["pick"]["time"], out["movedSelected"]])
    change = max(abs(out["after"][p] - out["before"][p]) for p in out["before"])
    assert change > 0.02, f"no curve moved at the new time ({change})"
    # Undo restores the tag and the curves exactly; redo brings the move back.
    assert out["undone"] == out["original"]
    assert all(out["afterUndo"][p] == pytest.approx(out["before"][p], abs=1e-6) for p in out["before"])
    assert out["redone"] == out["moved"]
    # Save: the file holds the edited track (after the nudges: +10 ms ten times, -10 ms ten
    # times each), the previous version is the backup, and no temp file is left.
    saved = json.loads(tags.read_text())
    assert saved["format"] == "lipsync.tags" and len(saved["tags"]) == len(original["tags"])
    times = [t["time"] for t in saved["tags"]]
    assert times == sorted(times)
    assert any(abs(t - moved_to) < 0.011 for t in times)
    assert json.loads((line / "line.tags.bak.json").read_text()) == original
    assert not [p for p in line.iterdir() if ".tmp" in p.name]
    lat = np.array(out["latencies"])
    print(f"edit -> re-solve -> curves redrawn on a {original['duration']:.1f} s line "
          f"({len(original['tags'])} tags): median {np.median(lat):.1f} ms, max {lat.max():.1f} ms "
          f"(target < 50 ms); of which HTTP round trip median "
          f"{np.median([p['request_ms'] for p in out['phases']]):.1f} ms, solve on the server "
          f"{np.median([p['server_ms'] for p in out['phases']]):.1f} ms, drawing "
          f"{np.median([p['draw_ms'] for p in out['phases']]):.1f} ms")
    assert len(lat) == 20


def test_malformed_tags_show_an_error(line, tmp_path):
    bad = tmp_path / "bad.tags.json"
    bad.write_text('{"format": "lipsync.tags", "version": 1, "duration": 2.0, "tags": [{"time": "soon", "viseme": "aa"}]}')
    ed = Editor(line / "line.wav", bad)
    try:
        out = ed.drive("--expect-error")
    finally:
        ed.stop()
    assert "bad.tags.json" in out["error"] and "time" in out["error"], out["error"]
    assert (ARTIFACTS / "editor-error.png").stat().st_size > 5000


def post(port: int, path: str, body: dict) -> tuple[int, dict]:
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"}, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def test_autotag_solve_and_export_over_the_api(line, tmp_path):
    """Auto-tag (the forced aligner on the audio), a solve with the velocity limit, and the
    clip and glb exports, on the same server the page talks to."""
    import shutil

    for f in ("line.wav", "line.tags.json"):
        shutil.copy(line / f, tmp_path / f)
    ed = Editor(tmp_path / "line.wav", tmp_path / "line.tags.json")
    try:
        code, auto = post(ed.port, "/api/edit/autotag", {"text": TEXT})
        assert code == 200, auto
        words = [t.get("word") for t in auto["tags"]["tags"] if t.get("word")]
        assert "fox" in words and "village" in words
        code, solved = post(ed.port, "/api/edit/solve", {"tags": auto["tags"], "methods": ["constraint", "baseline"],
                                                         "max_velocity": 3.0})
        assert code == 200 and set(solved["methods"]) == {"constraint", "baseline"}
        assert solved["methods"]["constraint"]["limited"], "a 3/s limit binds somewhere in 10 s of speech"
        code, bad = post(ed.port, "/api/edit/solve", {"tags": {"format": "lipsync.tags", "version": 1,
                                                               "duration": 1, "tags": [{"time": 0, "viseme": "zz"}]}})
        assert code == 422 and "zz" in bad["detail"]
        for kind in ("clip", "glb"):
            code, out = post(ed.port, "/api/edit/export", {"tags": auto["tags"], "method": "constraint", "kind": kind})
            assert code == 200, out
            assert Path(out["written"]).stat().st_size > 1000
        glb = tmp_path / "line.constraint.glb"
        assert validate_gltf(glb)["issues"]["numErrors"] == 0
    finally:
        ed.stop()


def _same_rotation(a, b, tol=1e-6) -> bool:
    """Quaternions ``a`` and ``b`` (x, y, z, w) are the same rotation (q and -q are)."""
    return abs(abs(float(np.dot(a, b))) - 1.0) < tol


def test_expressive_layer_in_the_preview_and_exports(line, tmp_path):
    """The page's Expressive box: the server re-solves with the layer (driven by the editor's
    recording), the preview turns the head and eyes exactly as lipsync_core.rotations says
    for the sampled angles; the glb export carries the turns and validates; a bad style is a
    422 naming it."""
    import shutil

    from lipsync_core.rotations import quaternions

    for f in ("line.wav", "line.tags.json"):
        shutil.copy(line / f, tmp_path / f)
    ed = Editor(tmp_path / "line.wav", tmp_path / "line.tags.json")
    try:
        out = ed.drive("--expressive")
        assert not out["errors"], out["errors"]
        assert "head_yaw" not in out["neutral"]
        assert {"head_yaw", "head_pitch", "eye_yaw", "blink", "brow_inner_up", "cheek"} <= set(out["layered"])
        turned = 0
        for f in out["frames"]:
            s = f["sample"]
            head = quaternions(s["head_yaw"], s["head_pitch"], s["head_roll"])[0]
            eye = quaternions(s["eye_yaw"], s["eye_pitch"])[0]
            assert _same_rotation(f["turns"]["head"], head), f
            assert _same_rotation(f["turns"]["eye_l"], eye) and _same_rotation(f["turns"]["eye_r"], eye), f
            turned += abs(s["head_pitch"]) > 0.2 or abs(s["head_yaw"]) > 0.2
        assert turned >= 4, "the head moves over most of a 10 s line"
        tags = json.loads((tmp_path / "line.tags.json").read_text())
        code, bad = post(ed.port, "/api/edit/solve", {"tags": tags, "expressive": True, "style": "shouty"})
        assert code == 422 and "shouty" in bad["detail"]
        code, res = post(ed.port, "/api/edit/export", {"tags": tags, "method": "constraint", "kind": "glb",
                                                        "expressive": True, "seed": 4})
        assert code == 200, res
        glb = Path(res["written"])
        from stimuli.gltf import read_glb

        doc, _ = read_glb(glb)
        paths = sorted((doc["nodes"][c["target"]["node"]]["name"], c["target"]["path"])
                       for c in doc["animations"][0]["channels"])
        assert paths == [("eye_l", "rotation"), ("eye_r", "rotation"), ("face", "weights"), ("head", "rotation")]
        assert validate_gltf(glb)["issues"]["numErrors"] == 0
    finally:
        ed.stop()
