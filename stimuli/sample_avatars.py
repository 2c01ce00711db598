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

from lipsync_core import rig
from lipsync_core.errors import InputError
from lipsync_core.visemes import default_visemes
from stimuli import arkit
from stimuli.avatar import conventions
from stimuli.character import MATERIALS, TARGETS, build_character, by_material
from stimuli.export import _normal_delta
from stimuli.gltf import GlbBuilder, Primitive

CONVENTIONS = ("arkit", "oculus", "vrm1", "vrm0")
#: VRoid Studio's names for the vowel and blink shapes, which VRM files commonly carry.
VROID_NAMES = {"aa": "Fcl_MTH_A", "ih": "Fcl_MTH_I", "ou": "Fcl_MTH_U", "E": "Fcl_MTH_E",
               "oh": "Fcl_MTH_O", "blink": "Fcl_EYE_Close"}


def viseme_pose(name: str) -> dict[str, float]:
    """Our blendshape weights (0..1) of viseme ``name``'s full pose."""
    cons = default_visemes()[name].constraints
    values = {}
    for p in rig.PARAMETERS:
        lo, hi = rig.value_range(p)
        c = cons.get(p)
        values[p] = np.array([min(max(c.pose_value(0.0), lo), hi) if c else 0.0])
    return {b: float(w[0]) for b, w in rig.blendshape_weights(values).items()}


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
    """Target names and the (targets x our targets) mix that builds each from our fields."""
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


def sample_avatar_builder(convention: str) -> GlbBuilder:
    names, mix = shape_mixes(convention)
    character = build_character()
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
    node = b.mesh("head", prims, MATERIALS, names)
    b.doc["extras"] = {"convention": convention, "generator": "lipsync character sample"}
    if convention in ("vrm1", "vrm0"):
        ext = _vrm_extension(convention, node, names)
        b.doc["extensions"] = ext
        b.doc["extensionsUsed"] = list(ext)
    return b


def write_sample_avatar(convention: str, path: str | Path) -> None:
    """Write our head in ``convention`` (one of `CONVENTIONS`) to ``path`` (.glb or .vrm)."""
    sample_avatar_builder(convention).write(path)
