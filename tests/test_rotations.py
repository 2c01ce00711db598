"""The head's turn and the gaze everywhere they show: the rig's conventions as rotations
(`lipsync_core.rotations`), the glb's node tree and rotation animation (validated), the
renderer, the study client's and the editor's `nodeTurner` and an engine's AnimationMixer (in
Node), and Live Link's rotation columns."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import EXAMPLE, ROOT
from lipsync_core import rotations
from lipsync_core.clip import write_clip
from lipsync_core.expressive import animate_expressive
from lipsync_core.methods import animate
from lipsync_core.tags import read_tags
from stimuli.arkit import livelink_csv
from stimuli.character import PIVOTS, build_character, client_rig, expression_target_weights
from stimuli.export import ROTATION_FPS, export_clips, rotation_keys, write_character
from stimuli.gltf import accessor_array, read_glb
from stimuli.render import node_transforms
from stimuli.validate import validate_gltf


@pytest.fixture(scope="module")
def expressive_clip():
    return animate_expressive(read_tags(EXAMPLE), "constraint", seed=5)


def test_the_rigs_signs():
    """+ yaw turns the face (+z) to the character's left (+x), + pitch tilts it down, + roll
    takes the top of the head (+y) to its left."""
    face, top = np.array([0, 0, 1.0]), np.array([0, 1.0, 0])
    assert np.allclose(rotations.matrices(90, 0)[0] @ face, [1, 0, 0], atol=1e-12)
    assert np.allclose(rotations.matrices(0, 90)[0] @ face, [0, -1, 0], atol=1e-12)
    assert np.allclose(rotations.matrices(0, 0, 90)[0] @ top, [1, 0, 0], atol=1e-12)
    # yaw first, then pitch about the turned x axis: the face still points down after a turn
    assert np.allclose(rotations.matrices(90, 90)[0] @ face, [0, -1, 0], atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.floats(-45, 45), st.floats(-30, 30), st.floats(-20, 20))
def test_quaternions_and_matrices_are_one_rotation(yaw, pitch, roll):
    q = rotations.quaternions(yaw, pitch, roll)[0]
    m = rotations.matrices(yaw, pitch, roll)[0]
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12) and abs(np.linalg.det(m) - 1) < 1e-12
    ry, rx, rz = (np.radians(a) for a in (yaw, pitch, -roll))
    Ry = np.array([[np.cos(ry), 0, np.sin(ry)], [0, 1, 0], [-np.sin(ry), 0, np.cos(ry)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
    Rz = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
    assert np.allclose(m, Ry @ Rx @ Rz, atol=1e-12)


def test_a_neutral_clip_turns_nothing():
    clip = animate(read_tags(EXAMPLE), "constraint")
    assert rotations.rotating_parts(clip) == () and rotation_keys(clip) == {}
    assert rotations.clip_angles(clip, [0.0], "head") is None
    assert expression_target_weights(clip, [0.0]) == {}


def _node_world(doc: dict) -> dict[str, np.ndarray]:
    """Rest world matrices of the glb's nodes by name (translations only: no rest rotation)."""
    out: dict[str, np.ndarray] = {}

    def walk(i, parent):
        n = doc["nodes"][i]
        m = parent.copy()
        m[:3, 3] += parent[:3, :3] @ np.asarray(n.get("translation", [0, 0, 0]))
        out[n["name"]] = m
        for c in n.get("children", []):
            walk(c, m)

    for root in doc["scenes"][0]["nodes"]:
        walk(root, np.eye(4))
    return out


def test_the_glb_tree_keeps_the_characters_coordinates(tmp_path):
    """Every mesh sits where the character's own vertices are (the nodes' offsets cancel), the
    turning nodes sit at their pivots, and only the face carries morph targets."""
    path = tmp_path / "head.glb"
    write_character(path)
    doc, binary = read_glb(path)
    world = _node_world(doc)
    for name, pivot in (("head", PIVOTS["head"]), ("eye_l", PIVOTS["eye_l"]), ("eye_r", PIVOTS["eye_r"])):
        assert np.allclose(world[name][:3, 3], pivot)
    character = build_character()
    rest = {}
    for p in character.parts:
        rest.setdefault(p.node, []).append(p.vertices)
    for node, mesh_node in (("head", "face"), ("eye_l", "eye_l_mesh"), ("eye_r", "eye_r_mesh"), ("neck", "neck_mesh")):
        mesh = doc["meshes"][next(n["mesh"] for n in doc["nodes"] if n["name"] == mesh_node)]
        got = np.concatenate([accessor_array(doc, binary, p["attributes"]["POSITION"]) for p in mesh["primitives"]])
        got = got @ world[mesh_node][:3, :3].T + world[mesh_node][:3, 3]
        want = np.concatenate(rest[node])
        assert got.shape == want.shape
        # the same set of points (primitives are merged by material, so compare sorted)
        assert np.allclose(np.sort(got, axis=0), np.sort(want, axis=0), atol=1e-6), node
        assert ("targets" in mesh["primitives"][0]) == (node == "head")


def test_the_rotation_animation_is_the_clips(expressive_clip, tmp_path):
    write_character(tmp_path / "head.glb")
    out = tmp_path / "anim.glb"
    export_clips([expressive_clip], tmp_path / "head.glb", out)
    assert validate_gltf(out)["issues"]["numErrors"] == 0
    doc, binary = read_glb(out)
    anim = doc["animations"][0]
    names = {doc["nodes"][c["target"]["node"]]["name"]: (c, anim["samplers"][c["sampler"]]) for c in anim["channels"]}
    assert set(names) == {"face", "head", "eye_l", "eye_r"}
    for node, part in (("head", "head"), ("eye_l", "eyes"), ("eye_r", "eyes")):
        c, sampler = names[node]
        assert c["target"]["path"] == "rotation" and sampler["interpolation"] == "LINEAR"
        t = accessor_array(doc, binary, sampler["input"]).astype(float)
        q = accessor_array(doc, binary, sampler["output"]).astype(float)
        assert abs(t[-1] - expressive_clip.duration) < 1e-6 and np.all(np.diff(t) > 0)
        assert len(t) >= expressive_clip.duration * ROTATION_FPS
        want = rotations.quaternions(*rotations.clip_angles(expressive_clip, t, part))
        assert np.allclose(q, want, atol=1e-6)
        assert np.ptp(q, axis=0).max() > 1e-3, f"{node} never turns"


def test_an_old_character_file_is_refused_for_a_turning_clip(expressive_clip, tmp_path):
    """A character glb without the nodes (made before rig version 2) cannot take the turns:
    a clear error naming the file, nothing written."""
    from lipsync_core.errors import InputError

    write_character(tmp_path / "head.glb")
    doc, binary = read_glb(tmp_path / "head.glb")
    for n in doc["nodes"]:
        if n["name"] == "head":
            n["name"] = "skull"
    from stimuli.gltf import GlbBuilder

    GlbBuilder.from_glb(doc, binary).write(tmp_path / "old.glb")
    with pytest.raises(InputError, match="'head' node"):
        export_clips([expressive_clip], tmp_path / "old.glb", tmp_path / "x.glb")
    assert not (tmp_path / "x.glb").exists()


def _about(pivot):
    m = np.eye(4)
    m[:3, 3] = -np.asarray(pivot)
    return m


def test_client_engine_and_renderer_turn_alike(expressive_clip, tmp_path):
    """The study client's nodeTurner (with clipSampler, as the page runs them), three's
    AnimationMixer on the exported glb, and the renderer's node transforms put every node in
    the same place at the same time."""
    write_character(tmp_path / "head.glb")
    export_clips([expressive_clip], tmp_path / "head.glb", tmp_path / "anim.glb")
    write_clip(tmp_path / "clip.json", expressive_clip)
    (tmp_path / "rig.json").write_text(json.dumps(client_rig()))
    times = np.linspace(0.05, expressive_clip.duration - 0.05, 7)
    r = subprocess.run(["node", str(ROOT / "tests" / "e2e" / "turns.mjs"), str(tmp_path / "anim.glb"),
                        str(tmp_path / "clip.json"), str(tmp_path / "rig.json"), ",".join(f"{t:.6f}" for t in times)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    from stimuli.video import frame_weights

    for k, t in enumerate(times):
        want = node_transforms(frame_weights(expressive_clip, float(t)))
        for way, tol in (("client", 1e-6), ("engine", 2e-4)):  # the engine slerps 60 keys/s
            world = out[way][k]["world"]
            for node in ("head", "eye_l", "eye_r", "neck"):
                got = np.array(world[node]).reshape(4, 4).T @ _about(PIVOTS[node])
                assert np.allclose(got, want[node], atol=tol), (way, node, t)


def test_the_renderer_turns_the_head_and_the_eyes():
    """A turn of the head moves the whole face in the frame; a gaze moves only the eyes'
    pixels (the band between brows and nose); a neutral pose draws the same frame as before."""
    from stimuli.render import FaceRenderer

    r = FaceRenderer(build_character(), 320, 240)
    try:
        rest = r.render({}).astype(int)
        head = np.abs(r.render({"head_yaw": 15.0}).astype(int) - rest).max(axis=2) > 24
        eyes = np.abs(r.render({"eye_yaw": 25.0}).astype(int) - rest).max(axis=2) > 24
        again = r.render({"eye_yaw": 0.0, "head_yaw": 0.0}).astype(int)
    finally:
        r.close()
    assert head.mean() > 0.02
    rows = np.flatnonzero(eyes.any(axis=1))
    assert eyes.sum() > 20 and np.ptp(rows) < 0.15 * eyes.shape[0], "the gaze moved more than the eyes"
    assert np.array_equal(again, rest)


def test_livelink_rotation_columns_are_radians_of_the_channels(expressive_clip):
    lines = livelink_csv(expressive_clip, fps=30).splitlines()
    header = lines[0].split(",")
    rows = np.array([[float(x) for x in line.split(",")[2:]] for line in lines[1:]])
    col = {name: rows[:, i - 2] for i, name in enumerate(header) if i >= 2}
    t = np.arange(len(rows)) / 30
    for column, channel in (("HeadYaw", "head_yaw"), ("HeadPitch", "head_pitch"), ("HeadRoll", "head_roll"),
                            ("LeftEyeYaw", "eye_yaw"), ("RightEyePitch", "eye_pitch")):
        assert np.allclose(col[column], np.radians(expressive_clip.curves[channel](t)), atol=2e-6), column
    assert np.all(col["LeftEyeRoll"] == 0) and np.ptp(col["LeftEyeYaw"]) > 0.01
    neutral = livelink_csv(animate(read_tags(EXAMPLE), "constraint"), fps=30).splitlines()[1:]
    assert all(float(x) == 0 for line in neutral for x in line.split(",")[-9:])


def test_the_client_aims_the_gaze_at_the_participant():
    """The study client re-aims an expressive clip's gaze (made toward its listener) at where
    the participant's head is: seenFrom agrees with look_at_angles, the eyes turn by the
    difference, glances keep their offset, and the rig's ranges hold."""
    from lipsync_core.expressive import look_at_angles

    rig = client_rig()
    eyes, viewer = [-0.42, 1.628, -1.084], [-0.28, 1.55, -0.26]  # the desktop view's camera
    script = (
        "import { aimGaze, seenFrom } from './study_app/web/shared/turns.js';"
        f"const rig = {json.dumps(rig)};"
        f"const e = {json.dumps(eyes)}, v = {json.dumps(viewer)};"
        "const seen = seenFrom({x: e[0], y: e[1], z: e[2]}, {x: v[0], y: v[1], z: v[2]});"
        "const out = [seen];"
        "for (const s of [{eye_yaw: 0, eye_pitch: 0}, {eye_yaw: 12, eye_pitch: -3}, {eye_yaw: 34, eye_pitch: 29}])"
        "  out.push(aimGaze({...s}, {yaw: 2, pitch: 1}, seen, rig.ranges));"
        "process.stdout.write(JSON.stringify(out));")
    r = subprocess.run(["node", "--input-type=module", "-e", script], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    seen, fixed, glance, edge = json.loads(r.stdout)
    want = look_at_angles(tuple(np.subtract(viewer, eyes)))
    assert np.allclose([seen["yaw"], seen["pitch"]], want, atol=1e-9)
    dy, dp = want[0] - 2, want[1] - 1
    assert np.allclose([fixed["eye_yaw"], fixed["eye_pitch"]], [dy, dp], atol=1e-9)
    assert np.allclose([glance["eye_yaw"], glance["eye_pitch"]], [12 + dy, -3 + dp], atol=1e-9)
    assert edge["eye_yaw"] == rig["ranges"]["eye_yaw"][1] and edge["eye_pitch"] <= rig["ranges"]["eye_pitch"][1]
    assert rig["eyes"] == [0.0, 0.028, 0.066]
