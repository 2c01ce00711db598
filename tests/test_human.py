"""The human character (issue #43): MakeHuman's CC0 head with our rig, its contacts true in
the geometry of the exported glb, everywhere the cartoon head goes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lipsync_core import rig
from lipsync_core.clip import read_clip, write_clip
from lipsync_core.visemes import default_visemes
from stimuli import contacts
from stimuli.character import TARGETS, client_rig
from stimuli.export import export_clips, weight_keys, write_character
from stimuli.heads import build_head
from stimuli.human import source
from stimuli.human.subdivide import catmull_clark
from stimuli.validate import validate_gltf
from stimuli.video import viseme_weights

ROOT = Path(__file__).resolve().parent.parent
LIPSYNC = [sys.executable, "-m", "lipsync_core"]
SENTENCES = [s for s in (ROOT / "benchmarks" / "sentences.txt").read_text().splitlines()
             if s and not s.startswith("#")]


@pytest.fixture(scope="module")
def heads(tmp_path_factory):
    out = tmp_path_factory.mktemp("heads")
    for kind in ("human", "cartoon"):
        write_character(out / f"{kind}.glb", build_head(kind))
    return out


@pytest.fixture(scope="module")
def long_clip(tmp_path_factory):
    """About a minute of speech (espeak-ng's exact timing) animated by the paper's method."""
    out = tmp_path_factory.mktemp("long")
    text = " ".join(SENTENCES[:25])
    subprocess.run([*LIPSYNC, "say", text, "-o", str(out / "a.wav"), "--tags", str(out / "a.tags")],
                   check=True, capture_output=True)
    clips = {}
    for method in ("constraint", "baseline"):
        subprocess.run([*LIPSYNC, "animate", str(out / "a.tags"), "--method", method, "-q",
                        "-o", str(out / f"{method}.clip")], check=True, capture_output=True)
        clips[method] = read_clip(out / f"{method}.clip")
    assert clips["constraint"].duration > 55
    return clips


def test_the_data_is_cc0_and_recorded(heads):
    assert "CC0 1.0" in (source.data_dir() / "LICENSE.md").read_text()
    doc = json.loads(_json_chunk(heads / "human.glb"))
    extras = doc["asset"]["extras"]["source"]
    assert extras["package"] == "anny" and extras["version"] == "0.6.2" and extras["license"] == "CC0-1.0"
    assert doc["extras"]["head"] == "human"


def _json_chunk(path) -> bytes:
    data = path.read_bytes()
    n = int.from_bytes(data[12:16], "little")
    return data[20:20 + n]


def test_the_human_glb_is_valid_and_small(heads):
    report = validate_gltf(heads / "human.glb")
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"][:5]
    assert (heads / "human.glb").stat().st_size <= 15e6


def test_both_heads_carry_the_same_targets(heads):
    for kind in ("human", "cartoon"):
        doc = json.loads(_json_chunk(heads / f"{kind}.glb"))
        assert doc["meshes"][0]["extras"]["targetNames"] == list(TARGETS)
        assert {n["name"] for n in doc["nodes"]} >= {"head", "eye_l", "eye_r", "neck"}


def _gap(geom, weights):
    return contacts.measure_pose(geom, weights)["gap_mm"]


def test_the_rig_means_the_same_on_the_human(heads):
    """Each articulator moves the human's mouth as its rig.toml doc says, with the same sign."""
    human = build_head("human")
    parts = {p.name: p for p in human.parts}
    geom = contacts.read_mouth(heads / "human.glb")
    low, up = geom.lower_lip, geom.upper_lip
    mid = np.abs(low.rest[:, 0]) < 0.004
    assert _gap(geom, {"jaw_down": 0.5}) > 8 and _gap(geom, {"mouth_open": 0.5}) > 2
    assert abs(_gap(geom, {"jaw_down": 0.3, "mouth_close": 0.3})) < 0.5  # the seal cancels the jaw
    lower_teeth = parts["lower_teeth"]
    assert lower_teeth.deltas["jaw_down"][:, 1].mean() < -0.005  # the lower teeth follow the jaw
    assert np.abs(parts["upper_teeth"].deltas["jaw_down"]).max() == 0
    assert parts["tongue"].deltas["jaw_down"][:, 1].mean() < 0
    tip = np.argmax(parts["tongue"].vertices[:, 2])
    assert parts["tongue"].deltas["tongue_up"][tip, 1] > 0.005 > -parts["tongue"].deltas["tongue_down"][tip, 1]
    width = np.ptp(up.rest[:, 0])
    wide = np.ptp(up.posed({"mouth_wide": 1.0})[:, 0])
    narrow = np.ptp(up.posed({"mouth_narrow": 1.0})[:, 0])
    assert wide > width > narrow
    assert low.deltas["lower_lip_in"][mid, 2].mean() < 0  # tucked back, under the teeth
    assert low.deltas["lower_lip_out"][mid, 2].mean() > 0 and up.deltas["upper_lip_out"][:, 2].mean() > 0
    assert up.deltas["upper_lip_in"][:, 2].mean() < 0
    assert low.deltas["jaw_forward"][mid, 2].mean() > 0 > low.deltas["jaw_back"][mid, 2].mean()
    corners = np.argsort(-np.abs(up.rest[:, 0]))[:4]
    assert up.deltas["mouth_up"][corners, 1].mean() > 0 > up.deltas["mouth_down"][corners, 1].mean()
    lashes = parts["lashes_l"]
    assert lashes.deltas["blink"][:, 1].mean() < -0.002  # the lids close over the eyes
    brow = parts["brow_l"]
    assert brow.deltas["brow_inner_up"][:, 1].max() > 0 > brow.deltas["brow_down"][:, 1].min()


def test_the_contacts_hold_on_every_visemes_full_pose(heads):
    geom = contacts.read_mouth(heads / "human.glb")
    visemes = default_visemes()
    for name in visemes.visemes:
        w = viseme_weights(name)
        values = rig.combine_weights({b: np.array([w.get(b, 0.0)]) for b in rig.BLENDSHAPES})
        kinds = contacts.classify(values)
        m = contacts.measure_pose(geom, w)
        if kinds["sealed"][0]:
            assert m["seal_share"] >= contacts.SEAL_WIDTH_SHARE, (name, m)
        if kinds["fv"][0]:
            assert m["tuck_mm"] <= contacts.TUCK_MM, (name, m)
        assert m["cross_mm"] <= contacts.PASS_MM and m["teeth_mm"] <= contacts.PASS_MM, (name, m)
    assert contacts.measure_pose(geom, viseme_weights("PP"))["seal_share"] == 1.0
    assert contacts.measure_pose(geom, viseme_weights("FF"))["tuck_mm"] < 0.5


@pytest.mark.parametrize("method", ["constraint", "baseline"])
def test_the_contacts_hold_over_a_minute_of_speech(heads, long_clip, method):
    geom = contacts.read_mouth(heads / "human.glb")
    _, frames, values = contacts.clip_weights(long_clip[method], fps=20)
    kinds = contacts.classify(values)
    s = contacts.contact_summary(geom, frames, kinds)
    assert s["sealed"] > 100 and s["fv"] > 20, s
    assert s["sealed_met"] == s["sealed"] and s["fv_met"] == s["fv"], s
    assert s["cross_mm"] <= contacts.PASS_MM and s["teeth_mm"] <= contacts.PASS_MM, s


def test_the_lip_gap_grows_with_the_aperture(heads):
    for kind in ("human", "cartoon"):
        aperture, gap = contacts.aperture_sweep(contacts.read_mouth(heads / f"{kind}.glb"))
        assert np.all(np.diff(gap) > 0), kind
        assert gap[0] < contacts.SEAL_GAP_MM


def test_the_measure_sees_an_open_seal_and_a_missed_tuck(heads):
    """The contact measure can fail: parted lips are not sealed, a lip away from the teeth
    does not reach them, a lip pushed into the teeth is inside them."""
    geom = contacts.read_mouth(heads / "human.glb")
    assert contacts.measure_pose(geom, {"jaw_down": 0.2})["seal_share"] < 0.2
    assert contacts.measure_pose(geom, {"lower_lip_out": 1.0})["tuck_mm"] > 3
    assert contacts.measure_pose(geom, {"jaw_up": 1.0, "lower_lip_in": 1.0, "jaw_back": 1.0})["teeth_mm"] >= 0
    assert contacts.measure_pose(geom, {"mouth_close": 1.0})["cross_mm"] > 5  # past the jaw: through


def test_a_seal_never_goes_past_the_jaw_and_a_tuck_rides_the_teeth():
    rng = np.random.default_rng(3)
    values = {p: rng.uniform(*rig.value_range(p), 2000) for p in rig.PARAMETERS}
    w = rig.blendshape_weights(values)
    jaw = np.maximum(values["jaw_down"], 0)
    assert np.all(w["mouth_close"] + w["lower_lip_lift"] <= jaw + 1e-12)
    assert np.allclose(w["mouth_close"] + w["mouth_press"], np.maximum(-values["mouth_open"], 0))
    assert np.all(w["lower_lip_lift"] <= np.maximum(values["lower_lip_in"], 0) + 1e-12)
    back = rig.combine_weights(w)
    for p in rig.PARAMETERS:
        assert np.allclose(back[p], np.clip(values[p], *rig.value_range(p))), p


def test_the_client_and_an_engine_play_the_same_weights(heads, long_clip, tmp_path):
    """The study client's clipSampler and three's AnimationMixer on the glb's keys give the
    weights lipsync_core.rig gives, press and lift included, on a minute of speech."""
    clip = long_clip["constraint"]
    export_clips([clip], heads / "human.glb", tmp_path / "anim.glb")
    write_clip(tmp_path / "clip.json", clip)
    (tmp_path / "rig.json").write_text(json.dumps(client_rig()))
    times = np.round(np.sort(np.random.default_rng(0).uniform(0.1, clip.duration - 0.1, 300)), 6)
    r = subprocess.run(["node", str(ROOT / "tests" / "e2e" / "weights.mjs"), str(tmp_path / "anim.glb"),
                        str(tmp_path / "clip.json"), str(tmp_path / "rig.json"), ",".join(f"{t:.6f}" for t in times)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout)
    want = rig.blendshape_weights(clip.evaluate(times))
    as_written = rig.blendshape_weights(read_clip(tmp_path / "clip.json").evaluate(times))  # keys rounded
    for name in rig.BLENDSHAPES:
        client = np.array([g.get(name, 0.0) for g in got["client"]])
        engine = np.array([g[name] for g in got["engine"]])
        assert np.abs(client - as_written[name]).max() < 1e-6, name
        assert np.abs(engine - want[name]).max() < 2e-3, name  # float32 keys, merged within 0.1 ms
    assert max(np.max(want["mouth_press"]), np.max(want["lower_lip_lift"])) > 0.05  # both exercised


def test_the_glbs_keys_are_the_clips_weights(long_clip):
    for clip in long_clip.values():
        times, values = weight_keys(clip)
        ts = np.sort(np.random.default_rng(1).uniform(0, clip.duration, 3000))
        k = np.clip(np.searchsorted(times, ts, side="right") - 1, 0, len(times) - 2)
        h = times[k + 1] - times[k]
        s = (ts - times[k]) / h
        want = rig.blendshape_weights(clip.evaluate(ts))
        for name in rig.BLENDSHAPES:
            j = TARGETS.index(name)
            got = ((2 * s**3 - 3 * s**2 + 1) * values[k, 1, j] + (s**3 - 2 * s**2 + s) * values[k, 2, j] * h
                   + (-2 * s**3 + 3 * s**2) * values[k + 1, 1, j] + (s**3 - s**2) * values[k + 1, 0, j] * h)
            assert np.abs(got - want[name]).max() < 2e-3, name


def test_catmull_clark_keeps_affine_maps_and_the_cubes_corners():
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    q = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
    s = catmull_clark(q, 8)
    assert np.allclose(np.asarray(s.matrix.sum(axis=1)).ravel(), 1.0)
    assert np.allclose(s.apply(v)[0], [2 / 9] * 3) and s.quads.shape == (24, 4)
    # an open grid keeps its boundary on the boundary's own curve (a straight edge stays straight)
    grid = np.array([[x, y, 0.0] for y in range(3) for x in range(3)])
    quads = np.array([[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8, 7]])
    g = catmull_clark(quads, 9).apply(grid)
    assert np.allclose(g[:, 2], 0) and np.isclose(g[:9][0, 0], 1 / 8 * 1 + 0 * 6 / 8)


def run_lipsync(*args, env=None):
    return subprocess.run([*LIPSYNC, *args], capture_output=True, text=True, env=env)


def test_an_unknown_kind_exits_2_and_writes_nothing(tmp_path):
    r = run_lipsync("character", "--kind", "robot", "-o", str(tmp_path / "x.glb"))
    assert r.returncode == 2 and "human, cartoon" in r.stderr
    assert not (tmp_path / "x.glb").exists()


def test_missing_data_exits_2_naming_the_make_step(tmp_path):
    env = {**os.environ, source.ENV: str(tmp_path / "nowhere")}
    for args in (("character", "-o", str(tmp_path / "x.glb")),
                 ("visemes-sheet", "-o", str(tmp_path / "x.png"))):
        r = run_lipsync(*args, env=env)
        assert r.returncode == 2 and "make human-data" in r.stderr, r.stderr
    assert not list(tmp_path.glob("x.*"))
    # the cartoon needs no data
    assert run_lipsync("character", "--kind", "cartoon", "-o", str(tmp_path / "c.glb"), env=env).returncode == 0


def test_a_stimulus_spec_names_its_head(tmp_path):
    from lipsync_core.errors import InputError
    from stimuli.build import load_spec

    spec = (ROOT / "stimuli" / "paper.toml").read_text()
    assert 'character = "human"' in spec
    for value, message in (('"robot"', "human, cartoon"),):
        bad = tmp_path / "bad.toml"
        bad.write_text(spec.replace('character = "human"', f"character = {value}"))
        with pytest.raises(InputError, match=message):
            load_spec(bad)
    both = tmp_path / "both.toml"
    both.write_text(spec.replace('character = "human"', 'character = "human"\nconvention = "arkit"'))
    with pytest.raises(InputError, match="avatar"):
        load_spec(both)


def test_the_paper_set_plays_the_human(stimuli_set):
    manifest = json.loads((stimuli_set / "manifest.json").read_text())
    assert manifest["character"]["kind"] == "head" and manifest["character"]["head"] == "human"
    assert manifest["character"]["source"]["license"] == "CC0-1.0"
    doc = json.loads(_json_chunk(stimuli_set / "character.glb"))
    assert doc["extras"]["head"] == "human"


def test_the_human_as_a_sample_avatar_and_on_video(tmp_path):
    """`character sample` and `render` take the human: a sample in each convention that
    `character inspect` can drive, and a short video of it."""
    for convention in ("arkit", "oculus", "vrm1", "vrm0"):
        sample = tmp_path / f"human-{convention}.{'vrm' if convention.startswith('vrm') else 'glb'}"
        assert run_lipsync("character", "sample", convention, "--kind", "human", "-o", str(sample)).returncode == 0
        r = run_lipsync("character", "inspect", str(sample), "--json", "--no-validate")
        report = json.loads(r.stdout)
        assert r.returncode == 0 and report["usable"], (convention, r.stderr)
    assert run_lipsync("say", "Bob", "-o", str(tmp_path / "b.wav"), "--tags", str(tmp_path / "b.tags")).returncode == 0
    assert run_lipsync("animate", str(tmp_path / "b.tags"), "-q", "-o", str(tmp_path / "b.clip")).returncode == 0
    r = run_lipsync("render", str(tmp_path / "b.clip"), "--audio", str(tmp_path / "b.wav"), "--size", "160x90",
                    "--kind", "human", "-o", str(tmp_path / "b.mp4"))
    assert r.returncode == 0 and (tmp_path / "b.mp4").stat().st_size > 1000, r.stderr


def test_the_indexed_surface_finds_what_trying_every_triangle_finds():
    from stimuli.human.parts import rounded_box
    from stimuli.surface import Surface, nearest_on_triangles

    v, f = rounded_box(2)
    tri = v[f]
    p = np.random.default_rng(2).uniform(-0.8, 0.8, (400, 3))
    s = Surface(tri)
    want, _, _ = nearest_on_triangles(p, tri)
    assert np.allclose(s.distance(p), want)
    inside = np.abs(p).max(axis=1) < 0.3  # well inside the block: deep; well outside: 0
    depth = s.depth(p)
    assert np.all(depth[inside] > 0.15) and np.all(depth[np.abs(p).max(axis=1) > 0.55] == 0)


def test_a_batch_line_plays_on_the_human(tmp_path):
    """A batch line's character may name our head: its glb is the human, and so is its video;
    a name that is neither a head nor a file is the line's error, naming both."""
    (tmp_path / "lines.csv").write_text("id,text,character,exports\n"
                                        "a,Bob met Fay,human,glb mp4\n"
                                        "b,Bob met Fay,robot,clip\n")
    r = run_lipsync("batch", str(tmp_path / "lines.csv"), "-o", str(tmp_path / "out"), "--jobs", "1")
    assert r.returncode != 0  # line b failed
    doc = json.loads(_json_chunk(tmp_path / "out" / "a" / "a.glb"))
    assert doc["extras"]["head"] == "human"
    assert (tmp_path / "out" / "a" / "a.mp4").stat().st_size > 1000
    report = (tmp_path / "out" / "report.csv").read_text()
    assert "robot" in report and "human, cartoon" in report


def test_the_expressive_layer_plays_on_the_human(heads, tmp_path):
    """An expressive clip's head turn, gaze and blinks reach the human: its glb gets the turns
    as rotations of head, eye_l and eye_r and the blinks as weights, and the renderer turns it."""
    from stimuli.avatars.reading import read_avatar
    from stimuli.render import FaceRenderer

    assert run_lipsync("say", "Can you keep a secret? I can't believe it.", "-o", str(tmp_path / "s.wav"),
                       "--tags", str(tmp_path / "s.tags")).returncode == 0
    r = run_lipsync("animate", str(tmp_path / "s.tags"), "--expressive", "--audio", str(tmp_path / "s.wav"),
                    "-q", "-o", str(tmp_path / "s.clip"))
    assert r.returncode == 0, r.stderr
    clip = read_clip(tmp_path / "s.clip")
    export_clips([clip], heads / "human.glb", tmp_path / "anim.glb")
    gltf = read_avatar(tmp_path / "anim.glb")
    nodes = {gltf.nodes[c.target.node].name for c in gltf.animations[0].channels if c.target.path == "rotation"}
    assert {"head", "eye_l", "eye_r"} <= nodes
    _, keys = weight_keys(clip)  # the weights the glb's animation carries
    assert keys[:, 1, TARGETS.index("blink")].max() > 0.05 and keys[:, 1, TARGETS.index("brow_inner_up")].max() > 0
    renderer = FaceRenderer(build_head("human"), 160, 120)
    try:
        rest, turned = renderer.render({}), renderer.render({"head_yaw": 15.0})
        blink = renderer.render({"blink": 1.0})
    finally:
        renderer.close()
    assert np.abs(rest.astype(int) - turned).mean() > 2 and np.abs(rest.astype(int) - blink).sum() > 0


def test_a_spec_without_a_character_keeps_the_cartoon(tmp_path):
    """Sets built before the human named no character: their spec still builds the cartoon, and
    says so in the manifest."""
    from stimuli.build import build_set

    text = (ROOT / "stimuli" / "paper.toml").read_text()
    head, _, _ = text.partition("[[phrases]]")
    spec = tmp_path / "old.toml"
    spec.write_text(head.replace('character = "human"\n', "")
                    + '[[phrases]]\nid = "secret"\ntext = "Can you keep a secret?"\n')
    manifest = build_set(spec, tmp_path / "set", render=False)
    assert manifest["character"]["head"] == "cartoon"
    assert json.loads(_json_chunk(tmp_path / "set" / "character.glb"))["extras"]["head"] == "cartoon"
