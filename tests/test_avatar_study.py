"""A stimulus set on the user's own avatar: the spec's ``character`` and ``retarget`` checked on
reading, the avatar and its retarget hashed into the manifest, one weights file per stimulus
(blinded), the video rendered from those weights, and the study client playing a trial on each
convention in headless Chromium with the weights the file holds."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from study_server import TOKEN, Server

from lipsync_core.errors import InputError
from stimuli.avatars.inspection import inspect_avatar
from stimuli.avatars.reading import read_avatar
from stimuli.avatars.samples import write_sample_avatar
from stimuli.avatars.weights import check_document, weights_at
from stimuli.build import build_set, load_spec

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = {"arkit": ("arkit", False, False), "oculus": ("oculus", False, False),
            "vrm1": ("vrm1", False, False), "vrm0": ("vrm0", False, False),
            "skinned": ("arkit", True, False), "bust": ("arkit", True, True)}


def spec_text(character: str, extra: str = "") -> str:
    return f'''format = "lipsync.stimuli-spec"
version = 1
methods = ["baseline", "constraint"]
character = "{character}"
{extra}
[[phrases]]
id = "practice"
text = "job"
practice = true

[[phrases]]
id = "nice"
text = "nice job"

[[phrases]]
id = "move"
text = "move up"
'''


def avatar_file(folder: Path, name: str) -> Path:
    conv, skinned, torso = VARIANTS[name]
    path = folder / f"{name}.{'vrm' if conv.startswith('vrm') else 'glb'}"
    if not path.exists():
        write_sample_avatar(conv, path, skinned=skinned, torso=torso)
    return path


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    """One set per variant, the later ones brought up to date from a copy of the first (only
    the character and the weights differ)."""
    base = tmp_path_factory.mktemp("avatar-sets")
    out = {}
    first = None
    for name in VARIANTS:
        spec = base / f"{name}.toml"
        spec.write_text(spec_text(avatar_file(base, name).name))
        folder = base / f"set-{name}"
        if first is not None:
            shutil.copytree(first, folder)
        out[name] = (folder, build_set(spec, folder, render=False))
        first = first or folder
    return base, out


def test_the_manifest_hashes_the_avatar_and_each_stimulus_has_weights(sets):
    base, built = sets
    folder, m = built["oculus"]
    c = m["character"]
    assert c["kind"] == "avatar" and c["convention"] == "oculus" and c["source"] == "oculus.glb"
    assert (folder / "character.glb").read_bytes() == (base / "oculus.glb").read_bytes()
    assert m["files"]["character.glb"]["sha256"] == c["source_sha256"]
    lo, hi = np.array(c["placement"]["mouth_min"]), np.array(c["placement"]["mouth_max"])
    assert (hi - lo)[1] > 0.05 and abs(c["placement"]["front"][2]) > 0.9  # our head faces +z
    # our head's mouth, 79 mm below its eyes (which are 28 mm over its origin): the client's
    # MOUTH_BELOW_EYES; the same on every convention of it (blinks and brows not counted)
    for name, (_, other) in built.items():
        p = other["character"]["placement"]
        mouth = (np.array(p["mouth_min"]) + np.array(p["mouth_max"])) / 2
        assert abs(mouth[1] - (0.028 - 0.079)) < 0.002, (name, mouth)
    for ph in m["phrases"]:
        for method, f in ph["methods"].items():
            assert "glb" not in f  # no copy of the user's avatar per stimulus
            raw = (folder / f["weights"]).read_text()
            doc = check_document(json.loads(raw))
            assert method not in raw and "solver" not in raw  # blinded
            assert doc["frames"] == len(np.arange(0, doc["duration"] + 0.5 / 60, 1 / 60))
    # the second build reused the first's audio, tags and clips: only avatar and weights are new
    skinned = built["skinned"][1]
    assert skinned["_skipped"] > 0 and skinned["files"]["practice/practice.wav"] == m["files"]["practice/practice.wav"]
    assert skinned["character"]["convention"] == "arkit"


def test_a_changed_avatar_rebuilds_the_weights_only(sets, tmp_path):
    base, built = sets
    folder = tmp_path / "set"
    shutil.copytree(built["arkit"][0], folder)
    spec = tmp_path / "spec.toml"
    avatar = tmp_path / "own.glb"
    shutil.copy(base / "arkit.glb", avatar)
    spec.write_text(spec_text("own.glb"))
    assert build_set(spec, folder, render=False)["_built"] == 0  # same bytes: nothing to do
    write_sample_avatar("oculus", avatar)
    m = build_set(spec, folder, render=False)
    assert m["_built"] == 1 + 3 * 2 and m["character"]["convention"] == "oculus"


@pytest.mark.parametrize("character, extra, field, message", [
    ("missing.glb", "", "character", "not found"),
    ("face.png", "", "character", ".glb or .vrm"),
    ("plain.glb", "", "character", "no face set"),
    ("arkit.glb", 'retarget = "nope.toml"', "retarget", "not found"),
    ("arkit.glb", 'retarget = "bad.toml"', "character", "format"),
])
def test_a_bad_character_is_refused_when_the_spec_is_read(tmp_path, character, extra, field, message):
    write_sample_avatar("arkit", tmp_path / "arkit.glb")
    gltf = read_avatar(tmp_path / "arkit.glb")
    gltf.meshes[0].extras = {}  # the head with its morph targets unnamed: nothing to drive
    gltf.save_binary(str(tmp_path / "plain.glb"))
    (tmp_path / "bad.toml").write_text('format = "other"\n')
    spec = tmp_path / "spec.toml"
    spec.write_text(spec_text(character, extra))
    with pytest.raises(InputError, match=message) as e:
        load_spec(spec)
    assert str(spec) in str(e.value) and field in str(e.value)


def test_retarget_needs_a_character(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(spec_text("x.glb").replace('character = "x.glb"', 'retarget = "t.toml"'))
    with pytest.raises(InputError, match="retarget needs character"):
        load_spec(spec)


def test_the_video_shows_the_weights_file(sets, tmp_path):
    """The set's video is rendered from the weights file the client plays: its frames equal
    the renderer's frames of the file's samples."""
    from stimuli.avatars.render import AvatarRenderer, MorphFrame
    from stimuli.video import render_video

    folder, m = sets[1]["vrm1"]
    f = m["phrases"][0]["methods"]["constraint"]
    doc = json.loads((folder / f["weights"]).read_text())
    from lipsync_core.clip import read_clip

    clip = read_clip(folder / f["clip"])
    out = tmp_path / "v.mp4"
    n = render_video(clip, folder / m["phrases"][0]["audio"], out, (160, 120), 30.0,
                     avatar=folder / "character.glb", morphs=doc)
    assert n == round(clip.duration * 30) and out.stat().st_size > 1000
    r = AvatarRenderer(folder / "character.glb", 160, 120)
    try:
        k = int(np.argmax([sum(sum(row) for row in (mm["weights"][2 * i] for mm in doc["meshes"]))
                           for i in range(n)]))
        posed = r.render(MorphFrame(weights_at(doc, k / 30)))
        rest = r.render(MorphFrame({}))
    finally:
        r.close()
    assert np.abs(posed.astype(int) - rest).sum() > 1000  # the file's weights move the face


def test_a_set_the_protocol_cannot_order_is_refused_at_start(sets, tmp_path):
    """One phrase of trials cannot be ordered without repeats: the server says so on start
    (it was a 500 at the first enrolment)."""
    from study_app.server import create_app

    folder = tmp_path / "set"
    shutil.copytree(sets[1]["arkit"][0], folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["phrases"] = [ph for ph in manifest["phrases"] if ph["id"] != "move"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InputError, match="no order avoids repeating a phrase.*2 trials over 1 phrases"):
        create_app(tmp_path / "data", folder)


@pytest.fixture(scope="module")
def servers(sets):
    started = {}
    try:
        for name, (folder, _) in sets[1].items():
            s = started[name] = Server(folder, folder.parent / f"data-{name}").start()
            p = s.call("POST", "/api/participants", TOKEN, {})[1]
            while (nxt := s.call("GET", "/api/session/next", p["token"])[1])["kind"] != "trial":
                assert s.answer(p["token"], nxt, f"{p['token'][:8]}-{nxt['unit']}")[0] == 200
            s.token, s.stimulus = p["token"], nxt["payload"]["stimulus"]
        yield started
    finally:
        for s in started.values():
            s.kill()


def test_the_server_gives_the_avatar_and_blinded_weights(servers, sets):
    """The avatar's weights reach the page as frames on the set's one layout: the weights file's
    numbers at its own rate, every target any method drives a column (so no method shows by
    the targets it leaves out)."""
    import numpy as np

    s = servers["oculus"]
    code, info = s.call("GET", "/api/character/info", s.token)
    assert code == 200 and info["kind"] == "avatar" and info["convention"] == "oculus"
    assert set(info) == {"kind", "convention", "placement", "frames", "listener"}  # no file names
    assert s.call("GET", "/api/character/info")[0] == 401
    folder, m = sets[1]["oculus"]
    docs = [check_document(json.loads((folder / f["weights"]).read_text()))
            for ph in m["phrases"] for f in ph["methods"].values()]
    layout = info["frames"]
    assert layout["kind"] == "avatar" and layout["fps"] == docs[0]["fps"]
    assert sorted(map(tuple, layout["channels"])) == sorted(
        {(mm["mesh"], t) for d in docs for mm in d["meshes"] for t in mm["targets"]})
    code, raw = s.call("GET", f"/api/stimulus/{s.stimulus}/frames", s.token, raw=True)
    frames = np.frombuffer(raw, "<f4").reshape(-1, len(layout["channels"]))
    practice = next(ph for ph in m["phrases"] if ph.get("practice"))
    doc = json.loads((folder / practice["methods"][m["methods"][0]]["weights"]).read_text())
    for k in range(0, min(len(frames), doc["frames"]), 7):
        for mesh, targets in weights_at(doc, k / layout["fps"]).items():
            for j, w in targets.items():
                assert abs(frames[k, layout["channels"].index([mesh, j])] - w) < 1e-6
    assert s.call("GET", "/api/stimulus/practice-nope/frames", s.token)[0] == 404


def test_the_study_page_plays_a_trial_on_each_avatar(servers, sets):
    """Each convention on the desktop, the skinned bust in VR too: the face rests before and
    after, it is in view where our head would be (a bust at our face's height, not stood on
    the floor), and every frame of playback shows the weights file's values at the playback
    time it was posed for (Python's reading of the file, not the client's); in VR the avatar
    is drawn in both eyes."""
    args = [f"{n}=http://127.0.0.1:{s.port}#{s.token}" for n, s in servers.items()]
    vr = servers["bust"]
    code, p = vr.call("POST", "/api/participants", TOKEN, {})
    while (nxt := vr.call("GET", "/api/session/next", p["token"])[1])["kind"] != "trial":
        assert vr.answer(p["token"], nxt, f"{p['token'][:8]}-{nxt['unit']}")[0] == 200
    args.append(f"bust_vr=http://127.0.0.1:{vr.port}#{p['token']}@vr")
    shots = ROOT / "test-artifacts" / "e2e" / "avatars"
    shutil.rmtree(shots, ignore_errors=True)
    shots.mkdir(parents=True)
    r = subprocess.run(["node", str(ROOT / "tests" / "e2e" / "avatar.mjs"), *args], capture_output=True,
                       text=True, timeout=480, cwd=ROOT,
                       env={**os.environ, "CHROMIUM": os.environ.get("CHROMIUM", "/usr/bin/chromium"),
                            "AVATAR_SHOTS": str(shots)})
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert sorted(p.stem for p in shots.glob("*.png")) == sorted(out)  # for a person to look at
    for name, res in out.items():
        variant = name.removesuffix("_vr")
        folder, m = sets[1][variant]
        assert res["errors"] == [], (name, res["errors"])
        assert res["kind"] == "trial" and res["character"] == "avatar"
        assert res["mode"] == ("vr" if name.endswith("_vr") else "desktop")
        assert res["restBefore"] and res["restAfter"], name
        assert res["standIn"] == (variant != "bust"), name  # a bust brings its own shoulders
        assert abs(res["faceWorld"][1] - 1.6) < 1e-6, name  # its eye line at our head's
        if not name.endswith("_vr"):  # the face's centre is in the window
            x, y = res["face"]
            assert 0 < x < res["viewport"]["width"] and 0 < y < res["viewport"]["height"], (name, res["face"])
        practice = next(ph for ph in m["phrases"] if ph["practice"])
        doc = json.loads((folder / practice["methods"][m["methods"][0]]["weights"]).read_text())
        assert len(res["samples"]) >= (1 if name.endswith("_vr") else 3), name
        peak = 0.0
        for sample in res["samples"]:
            want = weights_at(doc, sample["t"])
            for mesh, targets in want.items():
                got = sample["meshes"][str(mesh)]
                for j, w in targets.items():
                    assert abs(got[j] - w) < 1e-5, (name, sample["t"], mesh, j, got[j], w)
                    peak = max(peak, w)
        if name.endswith("_vr"):
            # At two software-rendered XR frames a second the frames miss the phrase's one
            # word (the desktop pages see it move); what VR adds is the avatar drawn in both eyes.
            tris = sum(mesh["triangles"] for mesh in inspect_avatar(sets[0] / "bust.glb", validate=False)["meshes"])
            assert res["stats"]["max_triangles"] >= 2 * tris, (res["stats"], tris)
        else:
            assert peak > 0.2, (name, peak, res["plays"], [s["t"] for s in res["samples"]])  # it moved


def test_the_editor_previews_and_exports_on_an_avatar(sets, tmp_path):
    """`lipsync edit --character AVATAR`: each solve carries the avatar's weights, the preview
    shows them at the playhead, and the glb export is the user's file with the clip added."""
    from study_server import free_port, wait_until_up

    from stimuli.validate import validate_gltf

    base, built = sets
    folder, m = built["oculus"]
    practice = next(ph for ph in m["phrases"] if ph["practice"])
    for key in ("audio", "tags"):
        shutil.copy(folder / practice[key], tmp_path / Path(practice[key]).name)
    audio, tags = tmp_path / "practice.wav", tmp_path / "practice.tags.json"
    port = free_port()
    log = tmp_path / "edit.log"
    lipsync = Path(os.environ.get("VIRTUAL_ENV", ROOT / ".venv")) / "bin" / "lipsync"
    with open(log, "w") as f:
        proc = subprocess.Popen([lipsync, "edit", audio, "--tags", tags, "--character", base / "oculus.glb",
                                 "--port", str(port)], stdout=f, stderr=subprocess.STDOUT)
    try:
        wait_until_up(f"http://127.0.0.1:{port}/api/edit/state", log)
        r = subprocess.run(["node", str(ROOT / "tests" / "e2e" / "editor_avatar.mjs"), f"http://127.0.0.1:{port}",
                            str(ROOT / "test-artifacts" / "e2e"), "0.3", "0.62", "0.75", "1.0"],
                           capture_output=True, text=True, timeout=300, cwd=ROOT)
        assert r.returncode == 0, r.stderr[-3000:]
        out = json.loads(r.stdout.strip().splitlines()[-1])
        import urllib.request

        req = urllib.request.Request(f"http://127.0.0.1:{port}/api/edit/export", method="POST",
                                     data=json.dumps({"tags": json.loads(tags.read_text()), "method": "constraint",
                                                      "kind": "glb"}).encode(),
                                     headers={"Content-Type": "application/json"})
        written = Path(json.loads(urllib.request.urlopen(req, timeout=120).read())["written"])
    finally:
        proc.terminate()
        proc.wait()
    assert out["errors"] == []
    doc = check_document(out["weights"])
    peak = 0.0
    for sample in out["samples"]:
        for j, w in weights_at(doc, sample["t"])[0].items():
            assert abs(sample["influences"][j] - w) < 1e-5, (sample["t"], j)
            peak = max(peak, w)
    assert peak > 0.2
    gltf = read_avatar(written)
    assert [a.name for a in gltf.animations] == ["constraint"]
    assert validate_gltf(written)["issues"]["numErrors"] == 0
