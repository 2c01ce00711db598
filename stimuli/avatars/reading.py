"""An avatar file read (glTF 2.0 / GLB / VRM, through pygltflib): its document, buffers and
accessors, meshes with their morph targets, and the nodes' world matrices. The first link of the
avatar chain: reading -> conventions -> retarget -> face -> weights -> export, render, samples,
inspection."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError

#: Extensions whose data we cannot decode here: compressed geometry and GPU texture formats.
UNDECODABLE = {
    "EXT_meshopt_compression": "meshopt-compressed buffers",
    "KHR_draco_mesh_compression": "Draco-compressed meshes",
    "KHR_texture_basisu": "Basis Universal (KTX2) textures",
}


CONVERT_HINT = ("convert it first, e.g. `npx @gltf-transform/cli copy IN OUT` (decompresses "
                "meshopt and Draco) and `npx @gltf-transform/cli png IN OUT` (textures)")


def check_decodable(gltf, path: str | Path, writing: bool = False) -> None:
    """InputError naming the extension unless lipsync can read every buffer it needs: a file
    that requires compressed data is refused; one ``writing`` into also when it only uses it
    (its fallback buffers hold no data, and a rewritten file's views would not fit them)."""
    listed = (gltf.extensionsUsed or []) if writing else (gltf.extensionsRequired or [])
    for ext in listed:
        if ext in UNDECODABLE:
            raise InputError(f"needs {ext} ({UNDECODABLE[ext]}), which lipsync cannot decode: {CONVERT_HINT}",
                             str(path))


@dataclass
class AvatarMesh:
    """One glTF mesh: the nodes that show it, its size, its morph targets (by name)."""

    name: str
    index: int
    nodes: list[int]
    primitives: int
    vertices: int
    triangles: int
    targets: list[str]
    skinned: bool


def read_avatar(path: str | Path):
    """The glTF document of a .glb, .vrm (a GLB) or .gltf file (a pygltflib ``GLTF2``)."""
    from pygltflib import GLTF2

    p = Path(path)
    try:
        head = p.open("rb").read(4)
    except OSError as e:
        raise InputError(f"cannot read the avatar ({e.strerror})", str(path)) from None
    if head != b"glTF":  # JSON: pygltflib would take any JSON as an empty glTF
        import json

        try:
            version = str(json.loads(p.read_text(encoding="utf-8")).get("asset", {}).get("version", ""))
        except (ValueError, AttributeError, UnicodeDecodeError):
            version = ""
        if not version.startswith("2"):
            raise InputError("not a glTF 2.0 file (a GLB, VRM or .gltf with asset.version 2.0)", str(path))
    try:
        gltf = GLTF2().load_binary(str(p)) if head == b"glTF" else GLTF2().load_json(str(p))
    except Exception as e:  # pygltflib raises whatever its parser meets
        raise InputError(f"not a readable glTF 2.0 file ({type(e).__name__}: {e})", str(path)) from None
    if gltf is None or not gltf.asset or not str(gltf.asset.version).startswith("2"):
        raise InputError("not a glTF 2.0 file (asset.version must be 2.0)", str(path))
    return gltf


def _target_names(mesh) -> list[str]:
    """Morph target names: ``mesh.extras.targetNames`` (three.js, Blender), else the first
    primitive's ``extras.targetNames``; unnamed targets are ``target<i>``."""
    count = max((len(p.targets or []) for p in mesh.primitives), default=0)
    for extras in [mesh.extras] + [p.extras for p in mesh.primitives]:
        names = (extras or {}).get("targetNames") if isinstance(extras, dict) else None
        if names and len(names) == count:
            return [str(n) for n in names]
    return [f"target{i}" for i in range(count)]


def avatar_meshes(gltf) -> list[AvatarMesh]:
    out = []
    for i, mesh in enumerate(gltf.meshes or []):
        nodes = [k for k, n in enumerate(gltf.nodes or []) if n.mesh == i]
        verts = tris = 0
        for p in mesh.primitives:
            n = gltf.accessors[p.attributes.POSITION].count if p.attributes.POSITION is not None else 0
            verts += n
            if p.mode in (None, 4):
                tris += (gltf.accessors[p.indices].count if p.indices is not None else n) // 3
        skinned = any(gltf.nodes[k].skin is not None for k in nodes)
        out.append(AvatarMesh(mesh.name or f"mesh{i}", i, nodes, len(mesh.primitives), verts, tris,
                              _target_names(mesh), skinned))
    return out


_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
               5126: np.float32}


_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def binary_of(gltf) -> list[bytes]:
    """The file's buffers, in order: a GLB's binary chunk, a data URI's bytes, or a .gltf's
    external file (relative to the .gltf's folder)."""
    import base64
    import urllib.parse

    out = []
    for i, buf in enumerate(gltf.buffers or []):
        if buf.uri is None:
            out.append(gltf.binary_blob() or b"")
        elif buf.uri.startswith("data:"):
            out.append(base64.b64decode(buf.uri.split(",", 1)[1]))
        else:
            path = Path(getattr(gltf, "_path", None) or ".") / urllib.parse.unquote(buf.uri)
            try:
                out.append(path.read_bytes())
            except OSError as e:
                raise InputError(f"buffer {i}: cannot read {path} ({e.strerror})",
                                 f"buffers[{i}].uri") from None
    return out


def _raw(gltf, blob, view_index: int, offset: int, count: int, dtype, width: int) -> np.ndarray:
    view = gltf.bufferViews[view_index]
    blob = blob[view.buffer or 0] if isinstance(blob, list) else blob
    item = np.dtype(dtype).itemsize * width
    stride = view.byteStride or item
    start = (view.byteOffset or 0) + offset
    if count == 0:
        return np.zeros((0, width), dtype)
    raw = np.frombuffer(blob, np.uint8, count=stride * (count - 1) + item, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (count, item), (stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def accessor_data(gltf, blob, index: int) -> np.ndarray:
    """An accessor's elements as a (count x width) array (count for SCALAR): strided views,
    sparse substitutions and normalized integers (as floats 0..1 or -1..1) handled. ``blob``:
    `binary_of`'s buffers (or one buffer's bytes). Data outside its buffer -> InputError."""
    try:
        return _accessor_data(gltf, blob, index)
    except (ValueError, IndexError, KeyError, TypeError) as e:
        raise InputError(f"cannot be read ({e})", f"accessors[{index}]") from None


def _accessor_data(gltf, blob, index: int) -> np.ndarray:
    acc = gltf.accessors[index]
    dtype, width = _COMPONENTS[acc.componentType], _WIDTHS[acc.type]
    if acc.bufferView is not None:
        out = _raw(gltf, blob, acc.bufferView, acc.byteOffset or 0, acc.count, dtype, width)
    else:
        out = np.zeros((acc.count, width), dtype)
    if acc.sparse is not None and acc.sparse.count:
        sp = acc.sparse
        idx = _raw(gltf, blob, sp.indices.bufferView, sp.indices.byteOffset or 0, sp.count,
                   _COMPONENTS[sp.indices.componentType], 1)[:, 0]
        vals = _raw(gltf, blob, sp.values.bufferView, sp.values.byteOffset or 0, sp.count, dtype, width)
        out = out.copy()
        out[idx.astype(np.int64)] = vals
    if acc.normalized and np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        out = np.maximum(out.astype(np.float64) / info.max, -1.0)
    return out[:, 0] if width == 1 else out


def _node_matrix(node) -> np.ndarray:
    if node.matrix:
        return np.array(node.matrix, float).reshape(4, 4).T  # glTF stores column-major
    return trs_matrix(node.translation, node.rotation, node.scale)


def trs_matrix(translation=None, rotation=None, scale=None) -> np.ndarray:
    """A glTF node's local matrix from translation, rotation (quaternion x, y, z, w), scale."""
    t = np.eye(4)
    t[:3, 3] = translation or (0, 0, 0)
    x, y, z, w = rotation or (0, 0, 0, 1)
    r = np.eye(4)
    r[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    s = np.diag([*(scale or (1, 1, 1)), 1.0])
    return t @ r @ s


def world_matrices(gltf) -> dict[int, np.ndarray]:
    """Node index -> world matrix, for the nodes of the default scene."""
    out: dict[int, np.ndarray] = {}
    scene = gltf.scenes[gltf.scene or 0] if gltf.scenes else None
    roots = list(scene.nodes) if scene else list(range(len(gltf.nodes)))
    stack = [(n, np.eye(4)) for n in roots]
    while stack:
        k, parent = stack.pop()
        out[k] = parent @ _node_matrix(gltf.nodes[k])
        stack += [(c, out[k]) for c in gltf.nodes[k].children or []]
    return out

