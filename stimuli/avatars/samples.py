"""Avatars in the conventions users' characters come with, made from our own head: ARKit's 52
blendshapes, the 15 Oculus visemes, VRM 1.0 and VRM 0.x. They exercise `lipsync character
inspect` and the retargeting on files whose right answer we know, and show users what each
convention looks like. Every shape is a combination of our head's displacement fields:

- ARKit: the 52 shapes whose combination through `arkit.toml` best reproduces each of our
  blendshapes (least squares through the table's pseudo-inverse); shapes the table never feeds
  are present and empty, as on a real ARKit face that lacks them;
- Oculus, VRM: each viseme's full pose (the baseline's) as one shape.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError
from stimuli import arkit
from stimuli.avatars.conventions import conventions
from stimuli.avatars.reading import trs_matrix
from stimuli.avatars.retarget import viseme_pose
from stimuli.character import (
    TARGETS,
    Character,
    _ellipsoid,
    build_character,
    by_material,
    vertex_normals,
)
from stimuli.export import _normal_delta
from stimuli.gltf import _ARRAY_BUFFER, GlbBuilder, Material, Primitive

CONVENTIONS = ("arkit", "oculus", "vrm1", "vrm0", "arkit+oculus")


#: VRoid Studio's names for the vowel and blink shapes, which VRM files commonly carry.
VROID_NAMES = {"aa": "Fcl_MTH_A", "ih": "Fcl_MTH_I", "ou": "Fcl_MTH_U", "E": "Fcl_MTH_E",
               "oh": "Fcl_MTH_O", "blink": "Fcl_EYE_Close"}


def arkit_matrix() -> tuple[list[str], np.ndarray]:
    """ARKit's names and the (52 x our targets) matrix of `arkit.toml`: ARKit = M @ ours."""
    t = arkit.table()
    names = list(t["arkit"])
    m = np.zeros((len(names), len(TARGETS)))
    for j, ours in enumerate(TARGETS):
        for name, factor in t["map"].get(ours, {}).items():
            m[names.index(name), j] = factor
    return names, m


def shape_mixes(convention: str) -> tuple[list[str], np.ndarray]:
    """Target names and the (targets x our targets) mix that builds each from our fields;
    ``a+b``: both sets on one mesh (as Ready Player Me avatars carry ARKit and Oculus)."""
    if "+" in convention:
        parts = [shape_mixes(c) for c in convention.split("+")]
        return [n for names, _ in parts for n in names], np.vstack([m for _, m in parts])
    if convention == "arkit":
        names, m = arkit_matrix()
        # shapes S with S @ M ~ ours, i.e. driving S by the table reproduces our fields
        return names, np.linalg.pinv(m).T
    if convention == "oculus":
        table = conventions()["conventions"]["oculus"]["targets"]
        names = list(table)
        visemes = [table[n] for n in names]
    elif convention in ("vrm1", "vrm0"):
        visemes = list(conventions()["conventions"][convention]["expressions"].values()) + ["blink"]
        names = [VROID_NAMES[v] for v in visemes]
    else:
        raise InputError(f"unknown convention {convention!r} (expected one of {', '.join(CONVENTIONS)})",
                         "--convention")
    mix = np.zeros((len(names), len(TARGETS)))
    for i, v in enumerate(visemes):
        pose = {"blink": 1.0} if v == "blink" else viseme_pose(v)
        for j, ours in enumerate(TARGETS):
            mix[i, j] = pose.get(ours, 0.0)
    return names, mix


def _vrm_extension(convention: str, node: int, names: list[str]) -> dict:
    c = conventions()["conventions"][convention]
    presets = list(c["expressions"]) + [c["blink"]]
    if convention == "vrm1":
        return {"VRMC_vrm": {
            "specVersion": "1.0",
            "meta": {"name": "lipsync sample head", "version": "1", "authors": ["lipsync kit"],
                     "licenseUrl": "https://vrm.dev/licenses/1.0/"},
            "humanoid": {"humanBones": {"head": {"node": node}}},
            "expressions": {"preset": {p: {"morphTargetBinds": [
                {"node": node, "index": i, "weight": 1.0}]} for i, p in enumerate(presets)}}}}
    return {"VRM": {
        "specVersion": "0.0", "meta": {"title": "lipsync sample head", "author": "lipsync kit"},
        "humanoid": {"humanBones": [{"bone": "head", "node": node}]},
        "blendShapeMaster": {"blendShapeGroups": [
            {"name": names[i], "presetName": p, "binds": [{"mesh": 0, "index": i, "weight": 100}]}
            for i, p in enumerate(presets)]}}}


def sample_avatar_builder(convention: str, head: Character | None = None) -> GlbBuilder:
    """Our head (``head``, default the cartoon) with ``convention``'s shapes mixed from its targets."""
    names, mix = shape_mixes(convention)
    character = head or build_character()
    prims = []
    for mesh in by_material(character):
        rest = [mesh.normals[a:b] for a, b in zip(mesh.offsets[:-1], mesh.offsets[1:], strict=True)]
        pairs = list(zip(mesh.parts, rest, strict=True))
        ours_p = np.stack([mesh.deltas[t] for t in TARGETS])          # (targets, n, 3)
        ours_n = np.stack([np.concatenate([_normal_delta(p, n, t) for p, n in pairs]) for t in TARGETS])
        pos = np.tensordot(mix, ours_p, axes=1)
        nrm = np.tensordot(mix, ours_n, axes=1)  # a linear mix of normal changes: close enough here
        pos[np.abs(pos) < 1e-9] = 0.0
        nrm[np.abs(nrm) < 1e-6] = 0.0
        prims.append(Primitive(mesh.vertices, mesh.normals, mesh.faces, mesh.material,
                               list(pos), list(nrm)))
    b = GlbBuilder("lipsync sample avatar")
    node = b.mesh("head", prims, character.materials, names)
    b.doc["extras"] = {"convention": convention, "generator": "lipsync character sample"}
    if convention in ("vrm1", "vrm0"):
        ext = _vrm_extension(convention, node, names)
        b.doc["extensions"] = ext
        b.doc["extensionsUsed"] = list(ext)
    return b


#: The skinned variant's file space: centimetres, Z up (as a Blender export without its axis
#: conversion), under an armature node that turns it back: a bind pose far from identity.
_ZUP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # y-up -> z-up


_CM = 100.0


def _texture_png() -> bytes:
    """A skin-toned texture with fine stripes, so a render shows whether it was sampled."""
    import io

    from PIL import Image

    h, w = 64, 64
    img = np.empty((h, w, 3), np.uint8)
    img[:] = (214, 170, 146)
    img[:, ::8] = (150, 200, 150)  # green stripes: nothing else in the scene is this hue
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def make_skinned(b: GlbBuilder) -> None:
    """Turn a sample into a skinned, textured avatar that shows the same head: vertices in
    centimetres with Z up, one joint whose world matrix times its inverse bind matrix maps them
    back, TEXCOORD_0 from a projection of the head, and a base-colour texture on the skin."""
    _to_centimetres_z_up(b)
    _add_armature(b)
    _add_skin_texture(b)


class _Floats:
    """A GLB builder's float32 VEC3 accessors, read and rewritten in place (same sizes)."""

    def __init__(self, b: GlbBuilder):
        self.doc, self.bin = b.doc, b.bin
        self.accessors = b.doc["accessors"]

    def rows(self, i: int) -> np.ndarray:
        acc = self.accessors[i]
        view = self.doc["bufferViews"][acc["bufferView"]]
        data = np.frombuffer(bytes(self.bin), np.float32, acc["count"] * 3, view.get("byteOffset", 0))
        return data.reshape(-1, 3)

    def put(self, view_index: int, values: np.ndarray) -> None:
        start = self.doc["bufferViews"][view_index].get("byteOffset", 0)
        data = np.ascontiguousarray(values, np.float32).tobytes()
        self.bin[start:start + len(data)] = data

    def rewrite(self, i: int, f) -> int:
        """Accessor ``i``'s rows through ``f``, in place, its bounds updated."""
        acc = self.accessors[i]
        out = f(self.rows(i).astype(float))
        self.put(acc["bufferView"], out)
        if "min" in acc:
            acc["min"] = [float(x) for x in out.astype(np.float32).min(axis=0)]
            acc["max"] = [float(x) for x in out.astype(np.float32).max(axis=0)]
        return i

    def rewrite_sparse(self, acc: dict, scale: float, bounds: bool) -> None:
        """A morph target's sparse values through the same change (scaled, Z up)."""
        sp = acc["sparse"]
        vview = self.doc["bufferViews"][sp["values"]["bufferView"]]
        vals = np.frombuffer(bytes(self.bin), np.float32, sp["count"] * 3,
                             vview.get("byteOffset", 0)).reshape(-1, 3).astype(float)
        vals = scale * vals @ _ZUP.T
        self.put(sp["values"]["bufferView"], vals)
        if bounds:
            full = np.vstack([vals, np.zeros((1, 3))]) if sp["count"] < acc["count"] else vals
            acc["min"] = [float(x) for x in full.min(axis=0)]
            acc["max"] = [float(x) for x in full.max(axis=0)]


def _to_centimetres_z_up(b: GlbBuilder) -> None:
    """Every primitive's positions, normals and morph targets in centimetres with Z up, one
    joint's weights on every vertex, and the skin's texture coordinates."""
    f = _Floats(b)
    accessors = f.accessors
    skin = next(i for i, m in enumerate(b.doc["materials"]) if m.get("name") == "skin")
    for prim in b.doc["meshes"][0]["primitives"]:
        at = prim["attributes"]
        p = f.rows(at["POSITION"]).astype(float)
        uv = np.column_stack([0.5 + np.arctan2(p[:, 0], p[:, 2] + 1e-9) / (2 * np.pi),
                              0.5 - p[:, 1] / 0.4])
        at["POSITION"] = f.rewrite(at["POSITION"], lambda v: _CM * v @ _ZUP.T)
        at["NORMAL"] = f.rewrite(at["NORMAL"], lambda v: v @ _ZUP.T)
        if prim["material"] == skin:
            at["TEXCOORD_0"] = b.accessor(uv.astype(np.float32), "VEC2", _ARRAY_BUFFER)
        n = len(p)
        joints = np.zeros((n, 4), np.uint8)
        view = b._view(joints.tobytes(), _ARRAY_BUFFER)
        accessors.append({"bufferView": view, "componentType": 5121, "count": n, "type": "VEC4"})
        at["JOINTS_0"] = len(accessors) - 1
        weights = np.zeros((n, 4), np.float32)
        weights[:, 0] = 1.0
        at["WEIGHTS_0"] = b.accessor(weights, "VEC4", _ARRAY_BUFFER)
        for t in prim.get("targets", []):
            for key in ("POSITION", "NORMAL"):
                acc = accessors[t[key]]
                if "sparse" in acc:
                    f.rewrite_sparse(acc, _CM if key == "POSITION" else 1.0, bounds=key == "POSITION")


def _add_armature(b: GlbBuilder) -> None:
    """A root that turns Z-up into Y-up and scales centimetres to metres, a head joint, and the
    skin whose inverse bind matrix maps the file's vertices back onto our head."""
    doc = b.doc
    armature = {"name": "Armature", "rotation": [-0.7071067811865476, 0.0, 0.0, 0.7071067811865476],
                "scale": [0.01, 0.01, 0.01], "children": [len(doc["nodes"]) + 1]}
    head_joint = {"name": "Head", "translation": [0.0, 0.0, 160.0]}
    doc["nodes"] += [armature, head_joint]
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 2)
    joint_world = (trs_matrix(None, armature["rotation"], armature["scale"])
                   @ trs_matrix(head_joint["translation"]))
    to_world = np.eye(4)
    to_world[:3, :3] = _ZUP.T / _CM  # file space -> our head's metres, Y up
    ibm = np.linalg.inv(joint_world) @ to_world
    doc["skins"] = [{"joints": [len(doc["nodes"]) - 1],
                     "inverseBindMatrices": b.accessor(ibm.T.reshape(1, 16).astype(np.float32), "MAT4"),
                     "skeleton": len(doc["nodes"]) - 2}]
    doc["nodes"][0]["skin"] = 0


def _add_skin_texture(b: GlbBuilder) -> None:
    """A base-colour texture on the skin material."""
    doc = b.doc
    png = b._view(_texture_png())
    doc["images"] = [{"bufferView": png, "mimeType": "image/png"}]
    doc["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]
    doc["textures"] = [{"sampler": 0, "source": 0}]
    for m in doc["materials"]:
        if m.get("name") == "skin":
            m["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
            m["pbrMetallicRoughness"]["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]


def add_torso(b: GlbBuilder) -> np.ndarray:
    """A torso under the head (an ellipsoid of 8k triangles from the neck down to 0.75 m below
    the eyes): a bust, which a viewer must not mistake for a full body to stand on the floor.
    Returns its vertices (m)."""
    v, f = _ellipsoid((0.0, -0.45, 0.0), (0.2, 0.3, 0.12), rows=64, cols=64)
    torso = Material("torso", (0.3, 0.35, 0.5, 1.0))
    b.mesh("torso", [Primitive(v, vertex_normals(v, f), f.astype(np.uint32), "torso")], {"torso": torso}, [])
    return v


def write_sample_avatar(convention: str, path: str | Path, skinned: bool = False,
                        torso: bool = False, head: Character | None = None) -> None:
    """Write our head (``head``, default the cartoon) in ``convention`` (one of `CONVENTIONS`)
    to ``path`` (.glb or .vrm); ``skinned``: the skinned, textured variant (`make_skinned`);
    ``torso``: with a bust."""
    b = sample_avatar_builder(convention, head)
    if skinned:
        make_skinned(b)
    if torso:
        add_torso(b)
    b.write(path)

