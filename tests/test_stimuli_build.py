"""stimuli build / check: the study's stimulus set, reproducible and incremental."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lipsync_core.errors import InputError
from stimuli.build import build_set, check_set, default_spec_path, load_spec
from stimuli.gltf import read_glb

LIPSYNC = Path(sys.executable).with_name("lipsync")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("set")
    manifest = build_set(None, out, size="160x120")
    return out, manifest


def test_manifest_lists_every_file(built):
    out, m = built
    assert m["format"] == "lipsync.stimuli" and m["methods"] == ["baseline", "constraint"]
    assert [p["id"] for p in m["phrases"]] == ["practice", "secret", "fine", "believe"]
    assert m["phrases"][0]["practice"] and not m["phrases"][1]["practice"]
    assert m["phrases"][1]["text"] == "Can you keep a secret?"
    assert len(m["visemes_sha256"]) == 64 and m["seed"] == 1 and m["packages"]["numpy"]
    # paper.toml speaks Festival's slt where it is installed, espeak-ng otherwise, and says which
    assert m["voice"]["requested"] == "festival"
    assert m["voice"]["engine"] == ("festival" if shutil.which("festival") else "espeak")
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} - {"manifest.json"}
    assert on_disk == set(m["files"])
    kinds = {e["kind"] for e in m["files"].values()}
    assert kinds == {"character", "wav", "tags", "clip", "glb", "plot", "video"}
    assert all(e["bit_stable"] == (e["kind"] not in ("plot", "video")) for e in m["files"].values())
    assert check_set(out) == []


def test_only_the_curves_differ_between_methods(built):
    out, m = built
    for ph in m["phrases"]:
        b, c = ph["methods"]["baseline"], ph["methods"]["constraint"]
        # One audio and one tags file per phrase, used by both clips.
        for name in ("clip",):
            for meth in (b, c):
                clip = json.loads((out / meth[name]).read_text())
                assert clip["duration"] == ph["duration"]
        gb, gc = read_glb(out / b["glb"]), read_glb(out / c["glb"])
        strip = lambda doc: {k: v for k, v in doc.items() if k not in ("animations", "accessors", "bufferViews", "buffers")}  # noqa: E731
        assert strip(gb[0]) == strip(gc[0])  # same character, materials, nodes
        assert gb[0]["animations"][0]["extras"]["audio"] == gc[0]["animations"][0]["extras"]["audio"] == Path(ph["audio"]).name
        assert gb[0]["animations"][0]["name"] == "baseline" and gc[0]["animations"][0]["name"] == "constraint"
        # Same mesh data: the character's buffer is a common prefix of both files' buffers.
        char = read_glb(out / "character.glb")[1]
        assert gb[1][: len(char)] == char and gc[1][: len(char)] == char
        cb = json.loads((out / b["clip"]).read_text())["parameters"]
        cc = json.loads((out / c["clip"]).read_text())["parameters"]
        assert cb != cc


def test_every_version_of_a_phrase_starts_and_ends_at_the_neutral_face(built):
    """Before and after the phrase (its lead-in and tail of silence) every method's face is the
    same, neutral one: a still frame cannot tell the conditions apart."""
    import soundfile as sf

    from lipsync_core.clip import read_clip

    out, m = built
    lead, tail = m["spec"]["silence"]["lead_in"], m["spec"]["silence"]["tail"]
    assert lead >= 0.2 and tail >= 0.2
    for ph in m["phrases"]:
        audio, sr = sf.read(out / ph["audio"], dtype="int16")
        assert not audio[: int(lead * sr)].any() and not audio[-int(tail * sr):].any()
        assert audio[int(lead * sr): -int(tail * sr)].any()
        still = [0.0, lead / 4, ph["duration"] - tail / 4, ph["duration"]]
        faces = []
        for meth in ph["methods"].values():
            values = read_clip(out / meth["clip"]).evaluate(still)
            faces.append({p: v.tolist() for p, v in values.items()})
            assert all(abs(x) < 1e-9 for v in values.values() for x in v), (ph["id"], values)
        assert all(f == faces[0] for f in faces)


def test_rebuild_is_deterministic_and_incremental(built, tmp_path):
    out, m = built
    again = build_set(None, tmp_path / "b", render=False)
    for rel, e in again["files"].items():
        assert e["sha256"] == m["files"][rel]["sha256"], rel
    # Up to date: nothing rebuilt.
    m2 = build_set(None, out, size="160x120")
    assert m2["_built"] == 0 and m2["_skipped"] == len(m["files"])
    # One phrase changed: only its files.
    spec = default_spec_path().read_text().replace("Oh yeah, everything's fine.", "Oh yes, all is well.")
    (tmp_path / "spec.toml").write_text(spec)
    copy = tmp_path / "c"
    shutil.copytree(out, copy)
    m3 = build_set(tmp_path / "spec.toml", copy, size="160x120")
    changed = {rel for rel, e in m3["files"].items() if e["sha256"] != m["files"][rel]["sha256"]}
    assert changed and all(rel.startswith("fine/") for rel in changed)
    assert m3["_built"] == 2 + 2 * 4  # wav, tags, and per method clip, glb, plot, video
    m4 = build_set(tmp_path / "spec.toml", copy, size="160x120", force=True)
    assert m4["_skipped"] == 0


def test_check_catches_a_modified_or_missing_file(built, tmp_path):
    out, _ = built
    copy = tmp_path / "set"
    shutil.copytree(out, copy)
    clip = copy / "secret" / "constraint.clip.json"
    clip.write_text(clip.read_text().replace('"constraint"', '"constrain"', 1))
    (copy / "fine" / "fine.wav").unlink()
    problems = check_set(copy)
    assert any("secret/constraint.clip.json: modified" in p for p in problems)
    assert any("fine/fine.wav: missing" in p for p in problems)
    r = subprocess.run([LIPSYNC, "stimuli", "check", copy], capture_output=True, text=True)
    assert r.returncode == 2 and "modified" in r.stderr
    r = subprocess.run([LIPSYNC, "stimuli", "check", out], capture_output=True, text=True)
    assert r.returncode == 0


def test_recorded_audio_and_hand_tags(tmp_path):
    rec = tmp_path / "rec"
    rec.mkdir()
    assert subprocess.run([LIPSYNC, "say", "Can you keep a secret?", "-o", rec / "secret.wav",
                           "--tags", rec / "hand.tags.json"]).returncode == 0
    spec = '''format = "lipsync.stimuli-spec"
version = 1
methods = ["constraint"]
[[phrases]]
id = "recorded"
text = "Can you keep a secret?"
audio = "rec/secret.wav"
[[phrases]]
id = "hand"
text = "Can you keep a secret?"
audio = "rec/secret.wav"
tags = "rec/hand.tags.json"
'''
    (tmp_path / "s.toml").write_text(spec)
    m = build_set(tmp_path / "s.toml", tmp_path / "out", render=False)
    aligned = json.loads((tmp_path / "out/recorded/recorded.tags.json").read_text())
    hand = json.loads((tmp_path / "out/hand/hand.tags.json").read_text())
    assert [t["word"] for t in aligned["tags"] if t.get("word")][0] == "Can"
    given = json.loads((rec / "hand.tags.json").read_text())
    assert [t["viseme"] for t in hand["tags"]] == [t["viseme"] for t in given["tags"]]
    # moved by the lead-in of silence the build adds before the recording
    assert [t["time"] for t in hand["tags"]] == pytest.approx([t["time"] + 0.4 for t in given["tags"]])
    assert hand["duration"] == pytest.approx(given["duration"] + 0.8)
    assert m["files"]["recorded/recorded.wav"]["sha256"] == m["files"]["hand/hand.wav"]["sha256"]


@pytest.mark.parametrize("edit,needle", [
    (lambda s: s.replace('methods = ["baseline", "constraint"]', 'methods = ["magic"]'), "methods"),
    (lambda s: s.replace('id = "fine"', 'id = "secret"'), "duplicate phrase id"),
    (lambda s: s.replace('text = "Can you keep a secret?"', 'text = ""'), "text is required"),
    (lambda s: s.replace('id = "secret"', 'id = "secret"\naudio = "nope.wav"'), "audio file not found"),
    (lambda s: s.replace('msaa = 0 ', 'msaa = 2 '), "render.msaa"),
    (lambda s: s.replace('velocity_mode = "paper"', 'velocity_mode = "fast"'), "solver.constraint"),
    (lambda s: s.replace('spans = false', 'spanz = false'), "unknown key.*spanz"),
    (lambda s: s.replace('[render]', '[rendr]'), r"line \d+ rendr: unknown key 'rendr'.*did you mean render"),
    (lambda s: s.replace('max_velocity = "auto"', 'max_velocty = "auto"'), "unknown key 'max_velocty'"),
    (lambda s: s.replace('lead_in = 0.4', 'lead_in = -1'), "silence.lead_in"),
    (lambda s: s.replace('lead_in = 0.4', 'leadin = 0.4'), "did you mean lead_in"),
    (lambda s: s.replace('methods = ["baseline", "constraint"]', 'methods = ["baseline", "mine"]'),
     "variant names its method"),
    (lambda s: s.replace('methods = ["baseline", "constraint"]', 'methods = ["baseline", "baseline"]'),
     "distinct"),
])
def test_bad_specs(tmp_path, edit, needle):
    p = tmp_path / "spec.toml"
    p.write_text(edit(default_spec_path().read_text()))
    with pytest.raises(InputError, match=needle):
        load_spec(p)


def test_each_method_has_its_own_solver_options(tmp_path):
    """The paper's method exactly (paper pass, instants) beside our improved one as a variant,
    in one set; the manifest records each clip's solver, options and rates."""
    spec = default_spec_path().read_text().replace(
        'methods = ["baseline", "constraint"]', 'methods = ["baseline", "constraint", "constraint_contact"]')
    # one limit for every phrase, as before "auto" (test_auto_velocity.py has the spec's own)
    spec = spec.replace('max_velocity = "auto"', "max_velocity = 5.0")
    spec = spec.replace("[render]", '[solver.constraint_contact]\nmethod = "constraint"\n'
                                     'velocity_mode = "contact"\nspans = true\n\n[render]')
    (tmp_path / "spec.toml").write_text(spec)
    m = build_set(tmp_path / "spec.toml", tmp_path / "out", render=False)
    fine = next(p for p in m["phrases"] if p["id"] == "fine")["methods"]
    assert fine["constraint"]["solver"] == fine["constraint_contact"]["solver"] == "constraint"
    assert fine["constraint"]["options"]["velocity_mode"] == "paper"
    assert fine["constraint"]["options"]["spans"] is False
    assert fine["constraint_contact"]["options"]["velocity_mode"] == "contact"
    assert fine["constraint_contact"]["options"]["max_velocity"]["jaw_down"] == 5.0  # shared [solver]
    assert "auto_velocity" not in fine["constraint"]
    assert fine["baseline"]["solver"] == "baseline"
    clip = json.loads((tmp_path / "out" / fine["constraint_contact"]["clip"]).read_text())
    assert clip["meta"]["options"]["velocity_mode"] == "contact"
    # at 5/s the paper's method loses one of the two F/V contacts of "everything's fine"; ours
    # keeps both (at the phrase's own limit the paper's keeps both too: test_auto_velocity.py)
    assert fine["constraint"]["rates"]["labiodental_tucked"]["hits"] < 2
    tucked = fine["constraint_contact"]["rates"]["labiodental_tucked"]
    assert (tucked["tags"], tucked["hits"]) == (2, 2)
    assert any(w.startswith("fine/constraint: F/V") for w in m["_warnings"])
    assert not any(w.startswith("fine/constraint_contact") for w in m["_warnings"])
    r = subprocess.run([LIPSYNC, "stimuli", "build", tmp_path / "spec.toml", "-o", tmp_path / "out",
                        "--no-video"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "warning: fine/constraint: F/V lower lip tucked 1/2" in r.stderr, r.stderr


def test_a_method_with_the_expressive_layer(tmp_path):
    """A variant with ``expressive = true`` (its style and seed) beside the plain method: its
    clips carry the expression channels, made from the phrase's audio; its glb blinks; the
    manifest says so; the plain method's clips are untouched by it."""
    from stimuli.character import TARGETS
    from stimuli.gltf import read_glb

    spec = default_spec_path().read_text().replace(
        'methods = ["baseline", "constraint"]', 'methods = ["constraint", "constraint_expressive"]')
    spec = spec.replace("[render]", '[solver.constraint_expressive]\nmethod = "constraint"\n'
                                     'expressive = true\nstyle = "emphatic"\nseed = 4\n\n[render]')
    (tmp_path / "spec.toml").write_text(spec)
    m = build_set(tmp_path / "spec.toml", tmp_path / "out", render=False)
    fine = next(p for p in m["phrases"] if p["id"] == "fine")["methods"]
    assert fine["constraint_expressive"]["expressive"] == {"style": "emphatic", "seed": 4}
    assert fine["constraint"]["expressive"] is None
    plain = json.loads((tmp_path / "out" / fine["constraint"]["clip"]).read_text())
    layer = json.loads((tmp_path / "out" / fine["constraint_expressive"]["clip"]).read_text())
    assert "head_pitch" in layer["parameters"] and "head_pitch" not in plain["parameters"]
    assert layer["meta"]["expressive"]["audio"] and layer["meta"]["expressive"]["seed"] == 4
    doc, _ = read_glb(tmp_path / "out" / fine["constraint_expressive"]["glb"])
    assert doc["meshes"][0]["extras"]["targetNames"] == list(TARGETS)
    # The study serves it blinded: every stimulus as frames on one layout (the layer's head and
    # gaze channels a column for the plain method too, at rest there), the same size per phrase;
    # where the gaze was aimed is the set's, in /api/character/info (the client re-aims it).
    import numpy as np
    from study_driver import answer_for
    from study_server import TOKEN, Server

    server = Server(tmp_path / "out", tmp_path / "data").start()
    try:
        token = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
        info = server.call("GET", "/api/character/info", token)[1]
        channels = info["frames"]["channels"]
        assert "head_pitch" in channels and info["listener"] == {"yaw": 0.0, "pitch": 0.0}
        pitch, sizes = [], {}
        while len(pitch) < 6:
            nxt = server.call("GET", "/api/session/next", token)[1]
            if nxt["kind"] == "done":
                break
            if nxt["kind"] == "trial":
                stim = nxt["payload"]["stimulus"]
                raw = server.call("GET", f"/api/stimulus/{stim}/frames", token, raw=True)[1]
                frames = np.frombuffer(raw, "<f4").reshape(-1, len(channels))
                pitch.append(bool(np.abs(frames[:, channels.index("head_pitch")]).max() > 1e-6))
                sizes.setdefault(nxt["payload"]["phrase"], set()).add(len(raw))
                server.call("POST", "/api/session/events", token, {"batch_id": f"e-{nxt['unit']}",
                            "unit": nxt["unit"], "items": [{"kind": "play", "t": 1.0}]})
            unit = type("U", (), {"kind": nxt["kind"], "payload": nxt["payload"], "name": nxt["unit"]})
            body = {"submission_id": f"x-{nxt['unit']}", "unit": nxt["unit"], "answer": answer_for(unit)}
            assert server.call("POST", "/api/session/submit", token, body)[0] == 200
    finally:
        server.kill()
    assert len(set(pitch)) == 2, pitch  # the layer's head moves, the plain method's rests
    assert all(len(v) == 1 for v in sizes.values()), sizes


@pytest.mark.parametrize("extra, needle", [
    ('expressive = "yes"', "expressive must be true or false"),
    ('expressive = true\nstyle = "shouty"', "unknown style 'shouty'"),
    ('style = "natural"', "apply with expressive = true"),
    ('expressive = true\nseed = 1.5', "seed must be an integer"),
])
def test_bad_expressive_options(tmp_path, extra, needle):
    spec = default_spec_path().read_text().replace("[render]", f"[solver.baseline]\n{extra}\n\n[render]")
    p = tmp_path / "spec.toml"
    p.write_text(spec)
    with pytest.raises(InputError, match=needle):
        load_spec(p)


def test_a_missing_voice_is_named_and_a_failed_build_leaves_nothing(tmp_path):
    """A Festival voice that is not installed: the spec's key for it, the installed voices, exit
    2, and no set folder. A build that fails half-way (a recording that is no audio) removes
    the new folder it started, and in an existing set only what that run added."""
    spec = default_spec_path().read_text().replace('name = "slt"', 'name = "nosuch"')
    spec = "\n".join(line for line in spec.splitlines() if not line.startswith("fallback"))
    (tmp_path / "spec.toml").write_text(spec)
    r = subprocess.run([LIPSYNC, "stimuli", "build", tmp_path / "spec.toml", "-o", tmp_path / "set"],
                       capture_output=True, text=True, timeout=300)
    from lipsync_core.speech import festival
    assert r.returncode == 2 and "voice.festival.name: Festival has no voice 'nosuch'" in r.stderr, r.stderr
    if festival.version() is not None:
        assert f"installed: {', '.join(festival.installed_voices())}" in r.stderr
    assert "Debian package a Festival" not in r.stderr and not (tmp_path / "set").exists()

    rec = tmp_path / "rec"
    rec.mkdir()
    assert subprocess.run([LIPSYNC, "say", "Can you keep a secret?", "-o", rec / "good.wav"]).returncode == 0
    (rec / "bad.wav").write_bytes(b"RIFF\0\0\0\0WAVEnot audio at all")
    two = '''format = "lipsync.stimuli-spec"
version = 1
methods = ["constraint"]
[[phrases]]
id = "good"
text = "Can you keep a secret?"
audio = "rec/good.wav"
[[phrases]]
id = "bad"
text = "Can you keep a secret?"
audio = "rec/BAD"
'''
    (tmp_path / "two.toml").write_text(two.replace("BAD", "bad.wav"))
    with pytest.raises(Exception):  # noqa: B017 - whatever the audio reader raises
        build_set(tmp_path / "two.toml", tmp_path / "new", render=False)
    assert not (tmp_path / "new").exists()
    (tmp_path / "one.toml").write_text(two.split("[[phrases]]\nid = \"bad\"")[0])
    build_set(tmp_path / "one.toml", tmp_path / "old", render=False)
    before = sorted(p.relative_to(tmp_path / "old") for p in (tmp_path / "old").rglob("*"))
    with pytest.raises(Exception):  # noqa: B017
        build_set(tmp_path / "two.toml", tmp_path / "old", render=False)
    assert sorted(p.relative_to(tmp_path / "old") for p in (tmp_path / "old").rglob("*")) == before
