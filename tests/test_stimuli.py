"""stimuli/: the character, its glTF, retargeting, rendering and video."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLE
from lipsync_core import rig
from lipsync_core.methods import animate
from lipsync_core.tags import read_tags
from stimuli.arkit import arkit_weights, livelink_csv, table
from stimuli.character import EYE_R, EYES, MOUTH_HALF_WIDTH, MOUTH_Y, TARGETS, build_character, pose_vertices
from stimuli.export import export_clips, weight_keys, write_character
from stimuli.gltf import accessor_array, read_glb
from stimuli.validate import validate_gltf

LIPSYNC = Path(sys.executable).with_name("lipsync")


@pytest.fixture(scope="module")
def character():
    return build_character()


@pytest.fixture(scope="module")
def head(tmp_path_factory, character):
    path = tmp_path_factory.mktemp("glb") / "head.glb"
    write_character(path, character)
    return path


def test_character_glb_validates(head):
    report = validate_gltf(head)
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"][:5]
    assert report["issues"]["numWarnings"] == 0
    info = report["info"]
    assert info["hasMorphTargets"] and 20000 <= info["totalTriangleCount"] <= 60000


def test_target_names_match_the_rig(head):
    doc, binary = read_glb(head)
    names = doc["meshes"][0]["extras"]["targetNames"]
    assert names == [*rig.BLENDSHAPES, "blink", "brow_inner_up", "brow_outer_up", "brow_down",
                     "cheek_squint", "cheek_puff"]
    for prim in doc["meshes"][0]["primitives"]:
        assert len(prim["targets"]) == len(TARGETS)
    mats = {m["name"] for m in doc["materials"]}
    assert {"skin", "lips", "teeth", "tongue", "cavity", "sclera", "iris", "brows"} <= mats


def test_targets_move_only_their_region(character):
    moved = {name: {p.name for p in character.parts if np.any(p.deltas[name])} for name in TARGETS}
    assert moved["blink"] == {"lid_l", "lid_r"}
    for name in ("brow_inner_up", "brow_outer_up", "brow_down"):
        assert moved[name] == {"brow_l", "brow_r"}, name
    assert moved["tongue_up"] == {"tongue"} and moved["tongue_down"] == {"tongue"}
    for name in TARGETS:
        if name not in ("blink", "brow_inner_up", "brow_outer_up", "brow_down"):
            assert not moved[name] & {"brow_l", "brow_r", "sclera_l", "iris_l", "hair", "nose", "lid_l"}, name
    assert "lower_teeth" in moved["jaw_down"] and "upper_teeth" not in moved["jaw_down"]
    # Mouth targets stay below the eyes (nothing above y = 12 mm moves by 0.2 mm or more).
    for name in ("mouth_wide", "mouth_narrow", "mouth_up", "mouth_open", "lower_lip_in", "jaw_down"):
        for p in character.parts:
            d = np.linalg.norm(p.deltas[name], axis=1)
            if d.max() > 2e-4:
                assert p.vertices[d > 2e-4, 1].max() < 0.012, (name, p.name)


def lip_gap(character, weights) -> float:
    """Vertical gap (m) between the lips at the middle of the mouth (negative: pressed)."""
    lips = next(p for p in character.parts if p.name == "lips")
    v = pose_vertices(lips, weights)
    mid = np.abs(lips.vertices[:, 0]) < 0.004
    upper = v[mid & (lips.lower_share < 0.5)]
    lower = v[mid & (lips.lower_share >= 0.5)]
    return float(upper[:, 1].min() - lower[:, 1].max())


def test_lips_seal_with_the_jaw_partly_open(character):
    assert lip_gap(character, {}) < 0.0005                                 # rest: together
    assert lip_gap(character, {"jaw_down": 0.6}) > 0.01                    # aa: open
    assert lip_gap(character, {"jaw_down": 0.2, "mouth_close": 0.25}) < 0  # PP: pressed
    # Opposing targets cancel.
    lips = next(p for p in character.parts if p.name == "lips")
    both = pose_vertices(lips, {"jaw_down": 0.5, "mouth_close": 0.5})
    assert np.allclose(both[lips.lower_share > 0.99], lips.vertices[lips.lower_share > 0.99], atol=2e-3)


def part(character, name):
    return next(p for p in character.parts if p.name == name)


def test_an_open_mouth_is_a_lens_not_a_box(character):
    # The corners are tied to the cheeks: the jaw takes the lower lip down less near them.
    lips = part(character, "lips")
    drop = -lips.deltas["jaw_down"][:, 1]
    lower = lips.lower_share > 0.99
    x = np.abs(lips.vertices[:, 0]) / MOUTH_HALF_WIDTH
    middle, near_corner = drop[lower & (x < 0.15)].mean(), drop[lower & (x > 0.85)].mean()
    assert middle > 0.008 and near_corner < 0.6 * middle  # a box: about equal


def test_ou_rounds_and_protrudes_the_lips(character):
    from stimuli.video import viseme_weights
    lips = part(character, "lips")
    rest, ou = lips.vertices, pose_vertices(lips, viseme_weights("ou"))
    width = lambda v: np.ptp(v[:, 0])  # noqa: E731
    assert width(ou) < 0.75 * width(rest)                          # narrowed by a quarter or more
    assert ou[:, 2].max() - rest[:, 2].max() > 0.004               # pushed forward 4 mm or more
    corners = np.abs(rest[:, 0]) > 0.85 * MOUTH_HALF_WIDTH
    assert (ou[corners, 2] - rest[corners, 2]).mean() > 0.003      # the corners come forward too
    # Pursed at the sides: near the corners the lips are closer together than in the middle.
    assert lip_gap(character, viseme_weights("ou")) > 0.002


def test_ff_tucks_the_lower_lip_under_the_upper_incisors(character):
    from stimuli.video import viseme_weights
    lips, teeth = part(character, "lips"), part(character, "upper_teeth")
    v = pose_vertices(lips, viseme_weights("FF"))
    middle = (np.abs(lips.vertices[:, 0]) < 0.008) & (lips.lower_share > 0.99)
    top = v[middle][np.argmax(v[middle, 1])]
    front = teeth.vertices[np.abs(teeth.vertices[:, 0]) < 0.008, 2].max()
    # The lower lip's top reaches above the incisors' edge, behind their front face.
    assert top[1] > teeth.vertices[:, 1].min() and top[2] < front
    rest_top = lips.vertices[middle][np.argmax(lips.vertices[middle, 1])]
    assert not rest_top[2] < front  # at rest the lip is in front of the teeth


def test_a_blink_closes_without_the_lid_sinking_into_the_eye(character):
    # Morphs move vertices along straight lines: a rotated lid cuts through the eyeball halfway
    # unless it sits far enough out.
    for side, centre in (("l", EYES[0]), ("r", EYES[1])):
        lid = part(character, f"lid_{side}")
        for w in np.linspace(0, 1, 11):
            r = np.linalg.norm(pose_vertices(lid, {"blink": w}) - centre, axis=1)
            assert r.min() > EYE_R, (side, w)
        closed = pose_vertices(lid, {"blink": 1.0})
        # Closed: the lid reaches below the eye's centre in front of the cornea.
        front = closed[closed[:, 2] > centre[2] + 0.6 * EYE_R]
        assert front[:, 1].min() < centre[1] - 0.3 * EYE_R


def test_animation_export_is_exact_and_validates(tmp_path, head):
    tags = read_tags(EXAMPLE)
    clips = [animate(tags, m) for m in ("baseline", "constraint")]
    out = tmp_path / "anim.glb"
    export_clips(clips, head, out, audio="nice_job.wav")
    report = validate_gltf(out)
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"][:5]
    doc, binary = read_glb(out)
    assert [a["name"] for a in doc["animations"]] == ["baseline", "constraint"]
    assert doc["animations"][1]["extras"]["audio"] == "nice_job.wav"
    sampler = doc["animations"][1]["samplers"][0]
    assert sampler["interpolation"] == "CUBICSPLINE"
    t = accessor_array(doc, binary, sampler["input"]).astype(float)
    vals = accessor_array(doc, binary, sampler["output"]).astype(float).reshape(len(t), 3, len(TARGETS))
    x = np.linspace(0, 0.999, 1500)
    i = np.clip(np.searchsorted(t, x, "right") - 1, 0, len(t) - 2)
    h = t[i + 1] - t[i]
    s = (x - t[i]) / h
    w = rig.blendshape_weights(clips[1].evaluate(x))
    for k, name in enumerate(rig.BLENDSHAPES):  # TARGETS begin with them
        p0, p1 = vals[i, 1, k], vals[i + 1, 1, k]
        m0, m1 = vals[i, 2, k] * h, vals[i + 1, 0, k] * h
        y = (2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0 + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * m1
        assert np.abs(y - w[name]).max() < 1e-5, name  # float32 storage


def test_weight_keys_split_at_zero_crossings():
    from lipsync_core.clip import Clip
    from lipsync_core.curves import Curve
    curves = {p: Curve.from_keys([0.0], [0.0]) for p in rig.PARAMETERS}
    curves["mouth_open"] = Curve.from_keys([0.0, 1.0], [-0.5, 0.5])
    curves["jaw_down"] = Curve.from_keys([0.0], [1.0])  # open, so the seal's side is mouth_close
    times, vals = weight_keys(Clip("x", 1.0, curves))
    assert np.any(np.isclose(times, 0.5))  # the crossing
    j_open, j_close = TARGETS.index("mouth_open"), TARGETS.index("mouth_close")
    k = int(np.flatnonzero(np.isclose(times, 0.5))[0])
    assert vals[k, 1, j_open] == 0 and vals[k, 0, j_open] == 0 and vals[k, 2, j_open] > 0
    assert vals[k, 0, j_close] < 0 and vals[k, 2, j_close] == 0


def test_arkit_table_and_livelink():
    t = table()
    assert len(t["arkit"]) == 52
    covered = set(t["map"]) | set(t["unmapped"])
    assert covered == set(TARGETS)
    assert all(name in t["arkit"] for targets in t["map"].values() for name in targets)
    w = arkit_weights({"jaw_down": np.array([0.5]), "mouth_close": np.array([0.25])})
    assert w["jawOpen"][0] == 0.5 and w["mouthClose"][0] == 0.25
    csv = livelink_csv(animate(read_tags(EXAMPLE), "constraint"), 30).splitlines()
    header = csv[0].split(",")
    assert header[:3] == ["Timecode", "BlendShapeCount", "EyeBlinkLeft"] and len(header) == 2 + 61
    assert "JawOpen" in header and len(csv) == 1 + 31
    row = csv[6].split(",")
    assert row[0] == "00:00:00:05.000" and row[1] == "61"


@pytest.fixture(scope="module")
def renderer(character):
    from stimuli.render import FaceRenderer
    r = FaceRenderer(character, 320, 240, distance=0.25, target=(0, -0.03, 0.04))
    yield r
    r.close()


def test_pp_and_aa_frames_differ_only_in_the_mouth(renderer):
    rest = renderer.render({}).astype(int)
    pp = renderer.render({"jaw_down": 0.2, "mouth_close": 0.25}).astype(int)
    aa = renderer.render({"jaw_down": 0.6, "mouth_open": 0.1}).astype(int)
    diff = np.abs(aa - pp).sum(axis=2) > 30
    ys, xs = np.nonzero(diff)
    assert diff.sum() > 300
    # The changed pixels sit in the lower middle of the frame (the mouth and chin), none up
    # where the eyes are.
    assert ys.min() > 240 * 0.35 and 320 * 0.2 < xs.mean() < 320 * 0.8
    # A sealed mouth shows no dark cavity; an open one does.
    def cavity(img):  # the mouth interior's dark red, lit: about (97, 64, 68)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        return int(((r > 60) & (r < 135) & (g < 85) & (b < 90) & (r - g > 15)).sum())
    # Sealed (PP) shows no more of the interior than the closed rest pose; open (aa) shows it.
    assert cavity(pp) <= cavity(rest) + 30 and cavity(aa) > cavity(rest) + 800


def test_tongue_tip_shows_on_dentals_and_alveolars(character):
    """TH, DD and nn show the tongue tip up at the upper incisors' edge, through the parted lips:
    rendered with the tongue green and the teeth blue, the green reaches up to the blue. Also
    what FF and aa must show."""
    from stimuli.render import FaceRenderer
    from stimuli.video import viseme_weights
    r = FaceRenderer(character, 320, 240, distance=0.25, target=(0, -0.03, 0.04),
                     colors={"tongue": (0.0, 1.0, 0.0), "teeth": (0.0, 0.0, 1.0)})

    def mask(img, c):
        i = img.astype(int)
        a, b = (k for k in range(3) if k != c)
        return (i[..., c] > i[..., a] + 40) & (i[..., c] > i[..., b] + 40)

    def tip_below_teeth(weights):
        """(tongue pixels, rows from the upper teeth's lower edge down to the tongue's top)."""
        img = r.render(weights)
        tongue, teeth = mask(img, 1), mask(img, 2)
        if not tongue.any():
            return 0, None
        top = np.nonzero(tongue.any(axis=1))[0].min()
        upper = np.nonzero(teeth[:top].any(axis=1))[0]
        return int(tongue.sum()), int(top - upper.max()) if len(upper) else None

    try:
        for name in ("TH", "DD", "nn"):
            w = viseme_weights(name)
            shown, gap = tip_below_teeth(w)
            assert shown >= 150 and gap is not None and gap <= 3, (name, shown, gap)
            # The same pose with the tongue down leaves a gap: the tip is what shows.
            _, low = tip_below_teeth(dict(w, tongue_up=0.0))
            assert low >= 5, (name, low)
        for name in ("sil", "PP", "FF"):
            assert tip_below_teeth(viseme_weights(name))[0] == 0, name
        # FF shows the upper incisors (resting on the tucked lower lip), sealed poses show no
        # teeth, aa shows the teeth and the tongue.
        shown = {name: r.render(viseme_weights(name)) for name in ("sil", "PP", "FF", "aa")}
        assert mask(shown["sil"], 2).sum() == mask(shown["PP"], 2).sum() == 0
        assert mask(shown["FF"], 2).sum() >= 300
        assert mask(shown["aa"], 2).sum() >= 300 and mask(shown["aa"], 1).sum() >= 500
        with pytest.raises(ValueError, match="no material"):
            FaceRenderer(character, 64, 64, colors={"tounge": (0, 1, 0)})
    finally:
        r.close()


def test_pipelined_frames_equal_single_frames_and_msaa_smooths(character, renderer):
    from stimuli.render import FaceRenderer
    seq = [{"jaw_down": 0.1 * k, "mouth_wide": 0.05 * k, "blink": 0.2 * (k % 2)} for k in range(5)]
    one_by_one = [renderer.render(w) for w in seq]
    renderer.render({})  # a different last pose, so nothing is served from the pose cache
    assert all(np.array_equal(a, b) for a, b in zip(renderer.frames(seq), one_by_one, strict=True))
    assert len(list(renderer.frames(iter(seq)))) == 5 and list(renderer.frames([])) == []
    # Multisampling blends the silhouette's pixels with the background: with every material
    # white, a sharp frame has (almost) only background and lit-white pixels, a smooth one many
    # in between.
    from stimuli.character import MATERIALS
    white = {m: (1.0, 1.0, 1.0) for m in MATERIALS}
    between = {}
    for msaa in (0, 4):
        r = FaceRenderer(character, 320, 240, msaa=msaa, colors=white)
        try:
            img = r.render(seq[3]).astype(int)
        finally:
            r.close()
        d = np.abs(img - img[0, 0]).sum(axis=2)  # distance from the background (a corner)
        between[msaa] = int(((d > 6) & (d < 150)).sum())
    assert between[4] > 40 and between[4] > 5 * between[0], between


def test_render_video_streams_and_length(tmp_path):
    from lipsync_core.speech.audio import write_wav
    from stimuli.video import render_video
    sr = 16000
    audio = (0.1 * np.sin(np.linspace(0, 600, int(0.9 * sr)))).astype(np.float32)
    wav = tmp_path / "a.wav"
    write_wav(wav, audio, sr)
    clip = animate(read_tags(EXAMPLE), "constraint")
    out = tmp_path / "v.mp4"
    n = render_video(clip, wav, out, (160, 120), 25.0, compare=animate(read_tags(EXAMPLE), "baseline"))
    assert n == round(0.9 * 25)
    import imageio_ffmpeg
    ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
    info = subprocess.run([ffmpeg, "-i", str(out)], capture_output=True, text=True).stderr
    assert info.count("Stream #") == 2 and "Video: h264" in info and "Audio: aac" in info
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == n
    pcm = subprocess.run([ffmpeg, "-loglevel", "error", "-i", str(out), "-map", "0:a", "-f", "s16le", "-ac", "1",
                          "-ar", str(sr), "-"], capture_output=True).stdout
    audio_secs = len(pcm) / 2 / sr
    assert abs(audio_secs - 0.9) < 1 / 25 + 0.03  # AAC pads a little at the edges
    assert abs(frames / 25 - 0.9) <= 1 / 25


def test_video_frame_k_shows_the_curves_at_k_over_fps(tmp_path, character):
    """Decoded frame k is the render of the clip at k / fps (closer to it than to its
    neighbours' times), and the frame in the /b/ of "job" shows the lips sealed."""
    import imageio_ffmpeg

    from lipsync_core.speech.audio import write_wav
    from stimuli.render import FaceRenderer
    from stimuli.video import frame_weights, render_video
    fps, size = 25.0, (320, 240)
    clip = animate(read_tags(EXAMPLE), "constraint")  # sil nn aa SS CH aa PP(0.78) sil(0.9), 1 s
    write_wav(tmp_path / "a.wav", np.full(16000, 1e-3, np.float32), 16000)
    n = render_video(clip, tmp_path / "a.wav", tmp_path / "v.mp4", size, fps, character=character)
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "v.mp4"))
    reader.__next__()  # the metadata
    video = [np.frombuffer(f, np.uint8).reshape(size[1], size[0], 3).astype(int) for f in reader]
    assert len(video) == n == 25
    cavity = FaceRenderer(character, *size, colors={"cavity": (0.0, 1.0, 0.0)})
    plain = FaceRenderer(character, *size)
    try:
        def interior(t):  # pixels of the mouth's inside shown at time t
            img = cavity.render(frame_weights(clip, t)).astype(int)
            return int(((img[..., 1] > img[..., 0] + 30) & (img[..., 1] > img[..., 2] + 30)).sum())
        renders = [plain.render(frame_weights(clip, k / fps)).astype(int) for k in range(n)]
        # frames that differ from both neighbours (one equal to a neighbour cannot tell times apart)
        moving = [k for k in range(1, n - 1) if np.abs(renders[k + 1] - renders[k - 1]).mean() > 0.3
                  and min(np.abs(renders[k + 1] - renders[k]).mean(),
                          np.abs(renders[k] - renders[k - 1]).mean()) > 0.01]
        assert len(moving) >= 8
        for k in moving:
            err = [np.abs(video[k] - renders[j]).mean() for j in (k - 1, k, k + 1)]
            assert err[1] < min(err[0], err[2]), (k, err)
        sealed = [k for k in range(n) if 0.78 <= k / fps < 0.9 and interior(k / fps) == 0]
        assert sealed, [interior(k / fps) for k in range(n)]
        k = sealed[0]
        dark = lambda img: int((img.sum(axis=2) < 150).sum())  # noqa: E731 - the cavity's dark red
        assert dark(video[k]) <= dark(renders[0]) + 5 and dark(video[round(0.3 * fps)]) > dark(renders[0]) + 40
    finally:
        cavity.close()
        plain.close()


def test_an_encoder_failure_leaves_no_file(tmp_path):
    from lipsync_core.speech.audio import write_wav
    from stimuli.video import EncodeError, render_video
    write_wav(tmp_path / "a.wav", np.full(8000, 1e-3, np.float32), 16000)
    clip = animate(read_tags(EXAMPLE), "constraint")
    with pytest.raises(EncodeError, match="H.264 encoder"):
        render_video(clip, tmp_path / "a.wav", tmp_path / "v.mp4", (160, 120), 25.0, preset="no-such-preset")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.wav"]  # no output, no temp files


def test_cli_character_export_render_errors(tmp_path):
    def run(*a):
        return subprocess.run([LIPSYNC, *map(str, a)], capture_output=True, text=True, timeout=300)
    assert run("character", "-o", tmp_path / "h.glb").returncode == 0
    assert run("animate", EXAMPLE, "-o", tmp_path / "c.json").returncode == 0
    r = run("export", tmp_path / "c.json", "--character", tmp_path / "h.glb", "-o", tmp_path / "a.glb")
    assert r.returncode == 0, r.stderr
    r = run("export", tmp_path / "c.json", "-o", tmp_path / "ll.csv")
    assert r.returncode == 0 and (tmp_path / "ll.csv").read_text().startswith("Timecode,BlendShapeCount")
    # A clip for another rig.
    other = json.loads((tmp_path / "c.json").read_text())
    other["parameters"]["brow_raise"] = other["parameters"].pop("mouth_frown")
    (tmp_path / "other.json").write_text(json.dumps(other))
    r = run("render", tmp_path / "other.json", "--audio", tmp_path / "none.wav", "-o", tmp_path / "v.mp4")
    assert r.returncode == 2 and "unknown parameter" in r.stderr and "\n" not in r.stderr.strip()
    r = run("render", tmp_path / "c.json", "--audio", tmp_path / "none.wav", "-o", tmp_path / "v.mp4")
    assert r.returncode == 2 and "none.wav" in r.stderr
    assert not (tmp_path / "v.mp4").exists()
    r = run("export", tmp_path / "c.json", "--character", tmp_path / "c.json", "-o", tmp_path / "b.glb")
    assert r.returncode == 2 and "not a glTF 2.0 file" in r.stderr and "c.json" in r.stderr
    r = run("visemes-sheet", "-o", tmp_path / "sheet.png")
    assert r.returncode == 0 and (tmp_path / "sheet.png").read_bytes()[:4] == b"\x89PNG"
    r = run("visemes-sheet", "--side", "-o", tmp_path / "side.png")
    from PIL import Image
    front, both = Image.open(tmp_path / "sheet.png"), Image.open(tmp_path / "side.png")
    assert r.returncode == 0 and both.size[1] > front.size[1]  # two views a tile: more rows
    r = run("render", tmp_path / "c.json", "--audio", tmp_path / "none.wav", "--msaa", "2", "-o", tmp_path / "v.mp4")
    assert r.returncode == 2 and "--msaa" in r.stderr
    from lipsync_core.speech.audio import write_wav
    write_wav(tmp_path / "a.wav", np.full(4000, 1e-3, np.float32), 16000)
    r = run("render", tmp_path / "c.json", "--audio", tmp_path / "a.wav", "--view", "side", "-o", tmp_path / "v.mp4")
    assert r.returncode == 2 and "no view 'side'" in r.stderr and "three-quarter" in r.stderr
    r = run("render", tmp_path / "c.json", "--audio", tmp_path / "a.wav", "--view", "three-quarter",
            "--size", "160x120", "-o", tmp_path / "v.mp4")
    assert r.returncode == 0 and (tmp_path / "v.mp4").stat().st_size > 1000


def test_mouth_line_is_where_the_lips_meet(character):
    lips = next(p for p in character.parts if p.name == "lips")
    assert abs(np.median(lips.vertices[:, 1]) - MOUTH_Y) < 0.004
