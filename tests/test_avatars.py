"""Users' characters: inspecting avatars, retargeting our rig to their face sets, and exporting
clips into their files. The avatars are our own head in each convention (`lipsync character
sample`), so the right answers are known."""

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import nnls

from conftest import EXAMPLE
from lipsync_core import rig
from lipsync_core.errors import InputError
from lipsync_core.methods import animate
from lipsync_core.tags import read_tags
from stimuli.avatars.conventions import detect_conventions
from stimuli.avatars.export import export_to_avatar
from stimuli.avatars.face import choose_retarget
from stimuli.avatars.inspection import inspect_avatar
from stimuli.avatars.reading import avatar_meshes, read_avatar
from stimuli.avatars.retarget import _nnls_rows, clip_blendshape_weights, load_table, retarget_weights
from stimuli.avatars.samples import CONVENTIONS, write_sample_avatar
from stimuli.gltf import read_glb
from stimuli.validate import validate_gltf

SINGLE = tuple(c for c in CONVENTIONS if "+" not in c)  # one face set each
LIPSYNC = Path(sys.executable).with_name("lipsync")


def run(*args):
    return subprocess.run([LIPSYNC, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def avatars(tmp_path_factory):
    d = tmp_path_factory.mktemp("avatars")
    out = {}
    for c in SINGLE:
        out[c] = d / f"{c}.{'vrm' if c.startswith('vrm') else 'glb'}"
        write_sample_avatar(c, out[c])
    return out


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """Our head with ARKit's 52 and the 15 Oculus visemes on one mesh, as Ready Player Me's carry."""
    path = tmp_path_factory.mktemp("both") / "both.glb"
    write_sample_avatar("arkit+oculus", path)
    return path


@pytest.fixture(scope="module")
def skinned(tmp_path_factory):
    path = tmp_path_factory.mktemp("skinned") / "skinned.glb"
    assert run("character", "sample", "arkit", "--skinned", "--kind", "cartoon", "-o", path).returncode == 0
    return path


@pytest.fixture(scope="module")
def clips():
    tags = read_tags(EXAMPLE)  # "Nice job": the /b/ of job seals
    return [("constraint", animate(tags, "constraint")), ("baseline", animate(tags, "baseline"))]


def test_inspect_finds_each_convention_and_what_it_cannot_show(avatars):
    found = {c: inspect_avatar(p, validate=False)["conventions"] for c, p in avatars.items()}
    assert {c: [d["convention"] for d in f] for c, f in found.items()} == {c: [c] for c in SINGLE}
    arkit, oculus, vrm1, vrm0 = (found[c][0] for c in SINGLE)
    assert (arkit["found"], arkit["of"], oculus["found"], oculus["of"]) == (52, 52, 15, 15)
    assert "tongue raise (T, D, N, L, TH)" in arkit["cannot_show"]  # ARKit has no tongue raise
    assert "lip seal (P, B, M)" in arkit["can_show"] and "lip seal (P, B, M)" in oculus["can_show"]
    for vrm in (vrm1, vrm0):  # five vowels: no seal, no lip-teeth contact
        assert vrm["found"] == 5 and vrm["blink"]
        assert {"lip seal (P, B, M)", "lower lip to teeth (F, V)"} <= set(vrm["cannot_show"])


def test_inspect_command_reports_and_refuses_a_file_without_a_face_set(avatars, tmp_path):
    r = run("character", "inspect", avatars["oculus"], "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["validator"]["errors"] == 0 and report["meshes"][0]["triangles"] > 10_000
    # the same head with its morph targets unnamed: nothing to drive
    gltf = read_avatar(avatars["oculus"])
    gltf.meshes[0].extras = {}
    bare = tmp_path / "bare.glb"
    gltf.save_binary(str(bare))
    r = run("character", "inspect", bare, "--no-validate")
    assert r.returncode == 2 and str(bare) in r.stderr and "no face set" in r.stderr
    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    r = run("character", "inspect", junk)
    assert r.returncode == 2 and str(junk) in r.stderr


#: glTF's defaults: pygltflib writes them out, which changes nothing a reader sees.
DEFAULTS = {"emissiveFactor": [0.0, 0.0, 0.0], "alphaMode": "OPAQUE", "alphaCutoff": 0.5,
            "doubleSided": False, "byteOffset": 0, "normalized": False, "mode": 4,
            "extensions": {}, "extras": {}}


def semantic(x):
    """A glTF JSON value with its spelled-out defaults removed."""
    if isinstance(x, dict):
        return {k: semantic(v) for k, v in x.items() if v is not None and DEFAULTS.get(k, object()) != v}
    if isinstance(x, list):
        return [semantic(v) for v in x]
    return x


def _read_weights(path: Path, animation: int) -> tuple[np.ndarray, np.ndarray]:
    gltf = read_avatar(path)
    blob = gltf.binary_blob()

    def data(index):
        acc = gltf.accessors[index]
        view = gltf.bufferViews[acc.bufferView]
        return np.frombuffer(blob, np.float32, acc.count, view.byteOffset + (acc.byteOffset or 0))
    s = gltf.animations[animation].samplers[0]
    t = data(s.input)
    return t, data(s.output).reshape(len(t), -1)


def test_export_keeps_the_file_and_adds_retargeted_weights(avatars, clips, tmp_path):
    for c, src in avatars.items():
        out = tmp_path / f"out-{src.name}"
        summary = export_to_avatar(clips, src, out)
        before, after = validate_gltf(src)["issues"], validate_gltf(out)["issues"]
        assert after["numErrors"] == 0 and after["numWarnings"] == before["numWarnings"], (c, after["messages"][:3])
        a, b = read_avatar(src), read_avatar(out)
        assert len(b.animations) == len(a.animations) + 2
        (ja, _), (jb, _) = read_glb(src), read_glb(out)
        for key in ("scene", "scenes", "nodes", "meshes", "materials", "skins", "images", "textures",
                    "samplers", "extensions", "extensionsUsed", "extras"):
            assert semantic(ja.get(key)) == semantic(jb.get(key)), (c, key)
        retarget, kind = choose_retarget(a)
        assert kind == c and summary["convention"] == c
        t, got = _read_weights(out, 0)
        want, _ = retarget_weights(clip_blendshape_weights(clips[0][1], t.astype(float)), retarget)
        names = a.meshes[0].extras["targetNames"]
        if c in ("vrm1", "vrm0"):  # expressions bound one-to-one to the shapes, in preset order
            want = {names[i]: w for i, w in enumerate(want.values())}
        expect = np.stack([want.get(n, np.zeros(len(t))) for n in names], axis=1).astype(np.float32)
        assert np.abs(got - expect).max() <= 1e-6, c  # float32 keys (times and weights)
        # exporting again into the result keeps what the first export added
        export_to_avatar(clips[:1], out, tmp_path / f"again-{src.name}")
        assert len(read_avatar(tmp_path / f"again-{src.name}").animations) == len(b.animations) + 1


def test_a_seal_survives_on_a_viseme_only_avatar(clips):
    """Oculus visemes: wherever our lips are pressed shut for the /b/ of job, PP is high."""
    from stimuli.avatars.conventions import conventions
    from stimuli.avatars.retarget import viseme_retarget

    clip = clips[0][1]
    t = np.arange(0, clip.duration, 1 / 120)
    ours = clip_blendshape_weights(clip, t)
    w, residual = retarget_weights(ours, viseme_retarget(conventions()["conventions"]["oculus"]["targets"], "oculus"))
    closing = ours["mouth_close"] + ours["mouth_press"]  # the seal, and what it presses past the jaw
    pressed = (closing >= 0.2) & (rig.measure("lip_aperture", clip.evaluate(t)) <= rig.CONTACTS["seal_max_aperture"])
    assert pressed.sum() >= 5
    assert w["viseme_PP"][pressed].min() >= 0.8
    assert w["viseme_PP"][~pressed & (closing < 0.05)].max() < 0.5
    assert residual.shape == t.shape and np.all(residual >= 0)


def test_the_batched_nnls_matches_scipys_active_set(tmp_path):
    rng = np.random.default_rng(3)
    A = np.abs(rng.normal(size=(17, 15))) * (rng.random((17, 15)) < 0.4)
    B = np.abs(rng.normal(size=(17, 40)))
    x = _nnls_rows(A, B)
    for j in range(B.shape[1]):
        ref, _ = nnls(A, B[:, j])
        f = np.linalg.norm(A @ x[:, j] - B[:, j])
        assert f <= np.linalg.norm(A @ ref - B[:, j]) + 1e-4


@pytest.mark.parametrize("body, where", [
    ('format = "other"\nversion = 1', "format"),
    ('format = "lipsync.retarget"\nversion = 7', "version"),
    ('format = "lipsync.retarget"\nversion = 1\ntargets = ["A"]\n[map]\nnot_ours = { A = 1.0 }', "map.not_ours"),
    ('format = "lipsync.retarget"\nversion = 1\ntargets = ["A"]\n[map]\njaw_down = { B = 1.0 }', "map.jaw_down.B"),
    ('format = "lipsync.retarget"\nversion = 1\ntargets = ["A"]\n[map]\njaw_down = { A = "x" }', "map.jaw_down.A"),
    ('format = "lipsync.retarget"\nversion = 1\n[visemes]\nMouth_P = "XX"', "visemes.Mouth_P"),
    ('format = "lipsync.retarget"\nversion = 1\ntargets = [', ""),
])
def test_a_bad_retarget_table_names_the_file_and_key(tmp_path, body, where):
    p = tmp_path / "map.toml"
    p.write_text(body)
    with pytest.raises(InputError) as e:
        load_table(p)
    assert str(p) in str(e.value) and where in str(e.value)


def test_a_users_own_names_through_a_table(avatars, clips, tmp_path):
    """An avatar whose shapes have names no convention knows: a table maps our blendshapes onto
    them, and the CLI exports through it."""
    gltf = read_avatar(avatars["arkit"])
    names = gltf.meshes[0].extras["targetNames"]
    gltf.meshes[0].extras = {"targetNames": [f"Face.{n}" for n in names]}
    custom = tmp_path / "custom.glb"
    gltf.save_binary(str(custom))
    assert run("character", "inspect", custom, "--no-validate").returncode == 2
    table = tmp_path / "custom.toml"
    table.write_text('format = "lipsync.retarget"\nversion = 1\ntargets = ["Face.jawOpen", "Face.mouthClose"]\n'
                     "[map]\njaw_down = { \"Face.jawOpen\" = 1.0 }\nmouth_close = { \"Face.mouthClose\" = 1.0 }\n")
    clip_file = tmp_path / "nj.clip.json"
    assert run("animate", EXAMPLE, "-o", clip_file).returncode == 0
    out = tmp_path / "custom-out.glb"
    r = run("export", clip_file, "--character", custom, "--retarget", table, "-o", out)
    assert r.returncode == 0, r.stderr
    t, got = _read_weights(out, 0)
    ours = clip_blendshape_weights(clips[0][1], t.astype(float))
    cols = [f"Face.{n}" for n in names]
    assert np.allclose(got[:, cols.index("Face.jawOpen")], np.clip(ours["jaw_down"], 0, 1), atol=1e-6)
    assert not got[:, cols.index("Face.mouthFunnel")].any()
    bad = tmp_path / "bad.toml"
    bad.write_text('format = "lipsync.retarget"\nversion = 1\ntargets = ["Nope"]\n[map]\njaw_down = { Nope = 1.0 }\n')
    r = run("export", clip_file, "--character", custom, "--retarget", bad, "-o", tmp_path / "x.glb")
    assert r.returncode == 2 and "--retarget" in r.stderr and not (tmp_path / "x.glb").exists()


#: The inside of our head's mouth painted blue: nothing else in a frame is (the background is
#: a bluish grey, the skinned sample's stripes green).
INSIDE = {"cavity": (0.0, 0.0, 1.0), "teeth": (0.0, 0.0, 1.0), "tongue": (0.0, 0.0, 1.0)}


def cavity(img):
    """Pixels of the inside of the mouth (painted blue)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(((b > r + 40) & (b > g + 40)).sum())


def test_the_b_of_job_is_sealed_on_every_avatar(avatars, skinned, clips):
    """Rendered at its seal, the /b/ of "job" shows no more of the mouth's interior than the
    rest pose, on each convention and on the skinned, textured variant (five vowels cannot seal,
    but the fit keeps VRM's lips together); the open /aa/ of "job" shows it."""
    from stimuli.avatars.render import AvatarRenderer
    from stimuli.video import frame_weights

    clip = clips[0][1]
    t = np.arange(0, clip.duration, 1 / 120)
    ap = rig.measure("lip_aperture", clip.evaluate(t))
    seal = float(t[np.argmin(np.where(t > 0.7, ap, np.inf))])  # the /b/ of job
    opened = float(t[np.argmax(np.where((t > 0.55) & (t < 0.8), ap, -np.inf))])  # its vowel
    for name, path in {**avatars, "skinned": skinned}.items():
        r = AvatarRenderer(path, 320, 240, view="mouth", colors=INSIDE)
        try:
            rest, b, aa = (r.render(frame_weights(clip, x)) for x in (0.0, seal, opened))
        finally:
            r.close()
        assert cavity(b) <= cavity(rest) + 20, (name, cavity(b), cavity(rest))
        assert cavity(aa) > cavity(rest) + 200, (name, cavity(aa), cavity(rest))


def test_the_skinned_textured_variant(skinned, avatars, tmp_path, clips):
    """Skinning at the rest pose and the texture are applied: the head stands upright in the
    same place as the plain file's, with the texture's green stripes; it inspects as skinned and
    exports with its skin kept."""
    from stimuli.avatars.render import AvatarRenderer

    report = inspect_avatar(skinned)
    assert report["skins"] == 1 and report["textures"] == 1 and report["meshes"][0]["skinned"]
    assert report["validator"]["errors"] == 0 and report["validator"]["warnings"] == 0
    frames, bounds = [], []
    for path in (skinned, avatars["arkit"]):
        r = AvatarRenderer(path, 320, 240)
        frames.append(r.render({}))
        bounds.append(r.face_bounds())
        r.close()
    for k in range(3):  # the same face bounds and facing, metres, Y up
        assert np.allclose(bounds[0][k], bounds[1][k], atol=1e-4), (bounds[0], bounds[1])
    green = [int(((f[..., 1].astype(int) - f[..., 0]) > 8).sum()) for f in frames]
    assert green[0] > 200 and green[1] < 20, green
    out = tmp_path / "skinned-talking.glb"
    export_to_avatar(clips, skinned, out)
    assert validate_gltf(out)["issues"]["numErrors"] == 0
    assert len(read_avatar(out).skins) == 1


def test_render_command_on_an_avatar_and_a_compressed_file(avatars, tmp_path):
    wav, tags, clip = tmp_path / "j.wav", tmp_path / "j.tags.json", tmp_path / "j.clip.json"
    assert run("say", "Job", "-o", wav, "--tags", tags).returncode == 0
    assert run("animate", tags, "-o", clip).returncode == 0
    out = tmp_path / "j.mp4"
    r = run("render", clip, "--audio", wav, "--character", avatars["oculus"], "--size", "320x240", "-o", out)
    assert r.returncode == 0 and out.stat().st_size > 1000, r.stderr
    gltf = read_avatar(avatars["oculus"])
    gltf.extensionsUsed = ["EXT_meshopt_compression"]
    gltf.extensionsRequired = ["EXT_meshopt_compression"]
    packed = tmp_path / "packed.glb"
    gltf.save_binary(str(packed))
    r = run("render", clip, "--audio", wav, "--character", packed, "-o", tmp_path / "x.mp4")
    assert r.returncode == 2 and "EXT_meshopt_compression" in r.stderr and "gltf-transform" in r.stderr
    assert not (tmp_path / "x.mp4").exists()
    assert "EXT_meshopt_compression" in inspect_avatar(packed, validate=False)["undecodable"]
    # export refuses it as render does, and writes nothing; so does a file that only uses it
    r = run("export", clip, "--character", packed, "-o", tmp_path / "x.glb")
    assert r.returncode == 2 and "EXT_meshopt_compression" in r.stderr and "gltf-transform" in r.stderr, r.stderr
    gltf.extensionsRequired = []
    gltf.save_binary(str(packed))
    r = run("export", clip, "--character", packed, "-o", tmp_path / "x.glb")
    assert r.returncode == 2 and "EXT_meshopt_compression" in r.stderr, r.stderr
    assert not (tmp_path / "x.glb").exists()


def test_inspect_takes_a_path_relative_to_where_it_runs(tmp_path):
    """The README's `lipsync character inspect avatar.vrm`, run beside the file: the validator
    reads it (no Node trace), and the report says so."""
    exe = Path(sys.executable).with_name("lipsync")
    assert subprocess.run([exe, "character", "sample", "vrm1", "-o", "avatar.vrm"], cwd=tmp_path,
                          capture_output=True).returncode == 0
    r = subprocess.run([exe, "character", "inspect", "avatar.vrm", "--json"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert "not_run" not in report["validator"] and report["validator"]["errors"] == 0, report["validator"]
    assert "ENOENT" not in r.stdout + r.stderr


def test_a_gltf_with_an_external_buffer(avatars, clips, tmp_path):
    """The JSON form with its .bin beside it: inspected and rendered like the GLB; export
    (which writes one binary file) asks for a GLB; a missing .bin is named."""
    from stimuli.avatars.render import AvatarRenderer

    doc, blob = read_glb(avatars["oculus"])
    doc["buffers"] = [{"byteLength": len(blob), "uri": "head%20data.bin"}]
    (tmp_path / "head data.bin").write_bytes(blob)
    path = tmp_path / "head.gltf"
    path.write_text(json.dumps(doc))
    report = inspect_avatar(path, validate=False)
    assert [c["convention"] for c in report["conventions"]] == ["oculus"]
    frames = []
    for p in (path, avatars["oculus"]):
        r = AvatarRenderer(p, 160, 120)
        frames.append(r.render({"jaw_down": 0.5}))
        r.close()
    assert np.array_equal(frames[0], frames[1])
    with pytest.raises(InputError, match="binary avatar"):
        export_to_avatar(clips[:1], path, tmp_path / "out.glb")
    (tmp_path / "head data.bin").unlink()
    clip_file = tmp_path / "c.clip.json"
    assert run("animate", EXAMPLE, "-o", clip_file).returncode == 0
    r = run("render", clip_file, "--audio", tmp_path / "none.wav", "--character", path, "-o", tmp_path / "x.mp4")
    assert r.returncode == 2
    with pytest.raises(InputError, match="head data.bin"):
        AvatarRenderer(path, 160, 120)


def test_an_avatar_without_normals_is_lit_smooth(avatars, tmp_path):
    """A file without NORMAL gets smooth vertex normals (trimesh's), lit close to the file's own."""
    from stimuli.avatars.render import AvatarRenderer

    gltf = read_avatar(avatars["oculus"])
    for mesh in gltf.meshes:
        for prim in mesh.primitives:
            prim.attributes.NORMAL = None
    bare = tmp_path / "no-normals.glb"
    gltf.save_binary(str(bare))
    frames = []
    for path in (avatars["oculus"], bare):
        r = AvatarRenderer(path, 160, 120)
        try:
            frames.append(r.render({}).astype(int))
        finally:
            r.close()
    diff = np.abs(frames[0] - frames[1]).mean()
    assert 0 < diff < 4, diff  # the same shading to a few levels, not flat facets or black


def _append_view(gltf, blob: bytearray, data: bytes) -> int:
    from pygltflib import BufferView

    while len(blob) % 4:
        blob.append(0)
    gltf.bufferViews.append(BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data)))
    blob.extend(data)
    return len(gltf.bufferViews) - 1


def _no_default_offsets(gltf) -> None:
    """pygltflib writes byteOffset 0 on accessors without a bufferView (sparse ones): invalid."""
    for acc in gltf.accessors:
        if acc.bufferView is None:
            acc.byteOffset = None


def _save_requiring(gltf, blob: bytearray, extension: str, path: Path) -> Path:
    """Write ``gltf`` with ``blob`` as its buffer, ``extension`` used and required."""
    gltf.extensionsUsed = [*(gltf.extensionsUsed or []), extension]
    gltf.extensionsRequired = [*(gltf.extensionsRequired or []), extension]
    gltf.buffers[0].byteLength = len(blob)
    gltf.set_binary_blob(bytes(blob))
    _no_default_offsets(gltf)
    gltf.save_binary(str(path))
    return path


def _quantize(gltf, blob: bytearray, index: int, dtype) -> int:
    """A copy of float accessor ``index`` as normalized ``dtype`` (KHR_mesh_quantization)."""
    from pygltflib import Accessor

    from stimuli.avatars.reading import accessor_data

    values = accessor_data(gltf, [bytes(blob)], index)
    q = np.round(np.clip(values, -1, 1) * np.iinfo(dtype).max).astype(dtype)
    width = q.shape[1] if q.ndim == 2 else 1
    row = q.dtype.itemsize * width
    pad = (-row) % 4  # vertex attributes are 4-byte aligned per element
    rows = np.zeros((len(q), row + pad), np.uint8)
    rows[:, :row] = q.reshape(len(q), -1).view(np.uint8)
    view = _append_view(gltf, blob, rows.tobytes())
    gltf.bufferViews[view].byteStride = row + pad
    old = gltf.accessors[index]
    gltf.accessors.append(Accessor(bufferView=view, componentType={np.int16: 5122, np.int8: 5120}[dtype],
                                   normalized=True, count=old.count, type=old.type,
                                   min=[int(x) for x in q.min(axis=0)] if old.min else None,  # raw, as glTF says
                                   max=[int(x) for x in q.max(axis=0)] if old.max else None))
    return len(gltf.accessors) - 1


def test_quantized_geometry_and_webp_textures_are_decoded(skinned, avatars, tmp_path):
    """KHR_mesh_quantization (positions, normals and morph deltas as normalized integers) and
    EXT_texture_webp (the texture only as WebP) render as the plain file does."""
    from PIL import Image
    from pygltflib import Image as GImage

    from stimuli.avatars.render import AvatarRenderer, _image

    gltf = read_avatar(avatars["oculus"])
    blob = bytearray(gltf.binary_blob())
    for mesh in gltf.meshes:
        for prim in mesh.primitives:
            prim.attributes.POSITION = _quantize(gltf, blob, prim.attributes.POSITION, np.int16)
            prim.attributes.NORMAL = _quantize(gltf, blob, prim.attributes.NORMAL, np.int8)
            for target in prim.targets or []:
                target["POSITION"] = _quantize(gltf, blob, target["POSITION"], np.int16)
    quantized = _save_requiring(gltf, blob, "KHR_mesh_quantization", tmp_path / "quantized.glb")

    textured = read_avatar(skinned)
    blob = bytearray(textured.binary_blob())
    png = _image(textured, [bytes(blob)], next(m for m in textured.materials if m.name == "skin"))
    buf = io.BytesIO()
    Image.fromarray(png).save(buf, format="WEBP", lossless=True)
    textured.images.append(GImage(bufferView=_append_view(textured, blob, buf.getvalue()), mimeType="image/webp"))
    for tex in textured.textures:
        tex.extensions = {"EXT_texture_webp": {"source": len(textured.images) - 1}}
        tex.source = None
    webp = _save_requiring(textured, blob, "EXT_texture_webp", tmp_path / "webp.glb")

    clip = animate(read_tags(EXAMPLE), "constraint")
    from stimuli.video import frame_weights

    for plain, variant in ((avatars["oculus"], quantized), (skinned, webp)):
        frames = []
        for path in (plain, variant):
            r = AvatarRenderer(path, 160, 120, view="mouth")
            try:
                frames.append([r.render(frame_weights(clip, t)).astype(int) for t in (0.0, 0.62)])
            finally:
                r.close()
        for a, b in zip(*frames, strict=True):
            assert np.abs(a - b).mean() < 1.0, (variant.name, np.abs(a - b).mean())
        assert np.abs(frames[1][0] - frames[1][1]).mean() > 1.0  # and the mouth still moves
    assert validate_gltf(quantized)["issues"]["numErrors"] == 0
    assert validate_gltf(webp)["issues"]["numErrors"] == 0


def test_the_convention_can_be_chosen_and_the_default_shows_the_most(avatars, both, tmp_path):
    """An avatar with ARKit and the Oculus visemes (as Ready Player Me's): the default is the
    set that shows more of speech on it, measured (the Oculus visemes carry the tongue);
    --convention picks the other for export and render, the stimulus spec and the editor; a
    set the file lacks is refused naming those it has."""
    from stimuli.avatars.face import AvatarFace, choose_retarget, measured

    gltf = read_avatar(both)
    assert choose_retarget(gltf)[1] == "oculus"
    assert choose_retarget(read_avatar(avatars["arkit"]))[1] == "arkit"  # one set: that one
    assert choose_retarget(gltf, convention="arkit")[1] == "arkit"
    with pytest.raises(InputError, match="no vrm1 face set.*it has: arkit, oculus"):
        choose_retarget(gltf, convention="vrm1")
    tags, clip = tmp_path / "l.tags.json", tmp_path / "l.clip.json"
    assert run("say", "Five very fine violins", "-o", tmp_path / "l.wav", "--tags", tags).returncode == 0
    assert run("animate", tags, "-o", clip).returncode == 0
    for conv in ("arkit", "oculus"):
        r = run("export", clip, "--character", both, "--convention", conv, "-o", tmp_path / f"{conv}.glb")
        assert r.returncode == 0 and f"({conv}," in r.stderr, r.stderr
    r = run("render", clip, "--audio", tmp_path / "l.wav", "--character", both, "--convention", "arkit",
            "--size", "160x120", "-o", tmp_path / "a.mp4")
    assert r.returncode == 0, r.stderr
    r = run("export", clip, "--character", both, "--convention", "vrm0", "-o", tmp_path / "x.glb")
    assert r.returncode == 2 and "--convention" in r.stderr and not (tmp_path / "x.glb").exists()
    assert AvatarFace.open(both, "arkit").kind == "arkit" and AvatarFace.open(both).kind == "oculus"
    from study_app.editor import _avatar
    assert _avatar(both, None, "arkit")[1]["convention"] == "arkit"
    # an ARKit set without the shapes that lift the lower lip cannot tuck it: measured on the
    # file, and said so
    g = read_avatar(avatars["arkit"])
    d = next(c for c in detect_conventions(g) if c["convention"] == "arkit")
    full = measured(g, avatar_meshes(g), d)
    lift = {"mouthRollLower", "mouthShrugLower", "mouthUpperUpLeft", "mouthUpperUpRight"}
    g.meshes[0].extras["targetNames"] = [f"unused{i}" if n in lift else n
                                         for i, n in enumerate(g.meshes[0].extras["targetNames"])]
    cut = measured(g, avatar_meshes(g), next(c for c in detect_conventions(g) if c["convention"] == "arkit"))
    assert full["lower lip to teeth (F, V)"] == 0 and cut["lower lip to teeth (F, V)"] > 0.15, cut


def test_inspect_says_what_each_convention_shows_on_the_file(both):
    r = run("character", "inspect", both, "--json", "--no-validate")
    report = json.loads(r.stdout)
    by = {c["convention"]: c for c in report["conventions"]}
    assert report["default_convention"] == "oculus"
    assert "tongue raise (T, D, N, L, TH)" in by["arkit"]["cannot_show"]
    assert "tongue raise (T, D, N, L, TH)" in by["oculus"]["can_show"]
    assert all(v >= 0 for c in by.values() for v in c["measured"].values())
    text = run("character", "inspect", both, "--no-validate").stdout
    assert "driven by default: oculus" in text and "retarget residual on this file" in text


def test_the_arkit_table_tucks_the_lower_lip():
    """F and V through ARKit: the lower lip rolled in and lifted (mouthRollLower, mouthShrugLower)
    and the upper lip off the teeth (mouthUpperUp), not a roll alone."""
    from stimuli.avatars.retarget import arkit_retarget, retarget_weights, viseme_pose

    pose = viseme_pose("FF")
    out, _ = retarget_weights({k: np.array([v]) for k, v in pose.items()}, arkit_retarget())
    assert pose["lower_lip_in"] > 0.5
    for name in ("mouthRollLower", "mouthShrugLower", "mouthUpperUpLeft", "mouthUpperUpRight"):
        assert out[name][0] > 0.1, (name, out[name][0])


def test_the_stimulus_spec_takes_a_convention(both):
    """`convention = "arkit"` beside `character` in a stimulus spec: checked when the spec is
    read (a set the file lacks, or a table and a convention both, refused naming the key), and
    the set's weights follow it."""
    from stimuli.set_character import check_character, retarget_of

    base, rel = both.parent, both.name
    check_character({"character": rel, "convention": "arkit"}, base, "spec.toml")
    assert retarget_of({"character": rel, "convention": "arkit"}, base) == "arkit"
    with pytest.raises(InputError, match="spec.toml: character: .*no vrm0 face set"):
        check_character({"character": rel, "convention": "vrm0"}, base, "spec.toml")
    with pytest.raises(InputError, match="convention needs character"):
        check_character({"convention": "arkit"}, base, "spec.toml")
    with pytest.raises(InputError, match="not both"):
        check_character({"character": rel, "convention": "arkit", "retarget": "t.toml"}, base, "spec.toml")


def test_render_says_why_an_avatar_is_framed_wide(avatars, tmp_path):
    """An avatar whose mouth targets move more than a face spans (here the sample at four times
    its size) is framed to all of it, small in the frame: render says so and names --view
    mouth; a face-sized one renders without the note."""
    tags, clip, wav = tmp_path / "j.tags.json", tmp_path / "j.clip.json", tmp_path / "j.wav"
    assert run("say", "Job", "-o", wav, "--tags", tags).returncode == 0
    assert run("animate", tags, "-o", clip).returncode == 0
    big = read_avatar(avatars["arkit"])
    big.nodes[0].scale = [4.0, 4.0, 4.0]
    big.save_binary(str(tmp_path / "big.glb"))
    for path, noted in ((avatars["arkit"], False), (tmp_path / "big.glb", True)):
        r = run("render", clip, "--audio", wav, "--character", path, "--size", "160x120", "-o", tmp_path / "x.mp4")
        assert r.returncode == 0, r.stderr
        assert ("--view mouth frames closer" in r.stderr) == noted, (path, r.stderr)
    import os

    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "x.mp4").stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_exported_avatars_and_videos_get_the_usual_file_mode(avatars, clips, tmp_path):
    """Not mkstemp's 0600: the mode a plain new file gets under the umask."""
    import os

    mask = os.umask(0)
    os.umask(mask)
    out = tmp_path / "talking.glb"
    export_to_avatar(clips, avatars["oculus"], out)
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask
