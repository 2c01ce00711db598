"""A small glTF 2.0 binary (GLB) writer and reader for our character: meshes with several
primitives, morph targets, materials, a node tree, and morph-weight and rotation animations.
Written here, no exporter library: the output is checked by the Khronos glTF-Validator in the
tests."""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError
from lipsync_core.fileio import write_atomic

_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


@dataclass
class Primitive:
    """Triangles with one material: positions and normals (n x 3, float32), indices (m x 3),
    and per morph target a position delta and a normal delta (n x 3 each)."""

    positions: np.ndarray
    normals: np.ndarray
    indices: np.ndarray
    material: str
    target_positions: list[np.ndarray] = field(default_factory=list)
    target_normals: list[np.ndarray] = field(default_factory=list)


@dataclass
class Material:
    name: str
    color: tuple[float, float, float, float]
    roughness: float = 0.6
    metallic: float = 0.0


class GlbBuilder:
    """Accumulates the JSON document and the binary buffer of one GLB file."""

    def __init__(self, generator: str = "lipsync-kit"):
        self.doc: dict = {"asset": {"version": "2.0", "generator": generator}, "scene": 0,
                          "scenes": [{"nodes": []}], "nodes": [], "meshes": [], "materials": [],
                          "accessors": [], "bufferViews": [], "buffers": []}
        self.bin = bytearray()
        self._materials: dict[str, int] = {}

    def _view(self, data: bytes, target: int | None = None) -> int:
        while len(self.bin) % 4:
            self.bin.append(0)
        view = {"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(data)}
        if target:
            view["target"] = target
        self.bin.extend(data)
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array: np.ndarray, kind: str, target: int | None = None,
                 bounds: bool = False) -> int:
        """Add an accessor for ``array`` (float32 or uint32) of glTF type ``kind``."""
        if array.dtype == np.uint32:
            comp = _UINT32
        else:
            array = np.ascontiguousarray(array, dtype=np.float32)
            comp = _FLOAT
        count = array.shape[0] if kind != "SCALAR" or array.ndim else 1
        acc = {"bufferView": self._view(array.tobytes(), target), "componentType": comp,
               "count": int(count if kind != "SCALAR" else array.size), "type": kind}
        if bounds:
            flat = array.reshape(acc["count"], -1)
            acc["min"] = [float(v) for v in flat.min(axis=0)]
            acc["max"] = [float(v) for v in flat.max(axis=0)]
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def sparse_vec3(self, dense: np.ndarray, bounds: bool = False) -> int:
        """A VEC3 float accessor holding only the rows of ``dense`` that are not zero (a sparse
        accessor over implicit zeros): morph targets move few of a part's vertices."""
        dense = np.asarray(dense, dtype=np.float32)
        rows = np.flatnonzero(np.any(dense != 0, axis=1))
        acc: dict = {"componentType": _FLOAT, "count": int(len(dense)), "type": "VEC3"}
        if rows.size:
            acc["sparse"] = {
                "count": int(rows.size),
                "indices": {"bufferView": self._view(rows.astype(np.uint32).tobytes()),
                            "componentType": _UINT32},
                "values": {"bufferView": self._view(np.ascontiguousarray(dense[rows]).tobytes())}}
        if bounds:
            full = np.vstack([dense[rows], np.zeros((1, 3), np.float32)]) if rows.size < len(dense) else dense
            acc["min"] = [float(v) for v in full.min(axis=0)]
            acc["max"] = [float(v) for v in full.max(axis=0)]
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    @classmethod
    def from_glb(cls, doc: dict, binary: bytes) -> GlbBuilder:
        """Continue an existing GLB (e.g. add animations to a character file)."""
        b = cls(doc.get("asset", {}).get("generator", "lipsync-kit"))
        b.doc = json.loads(json.dumps(doc))
        for key in ("accessors", "bufferViews", "materials", "meshes", "nodes"):
            b.doc.setdefault(key, [])
        b.bin = bytearray(binary)
        b._materials = {m.get("name"): i for i, m in enumerate(b.doc["materials"])}
        return b

    def material(self, m: Material) -> int:
        if m.name not in self._materials:
            self.doc["materials"].append({"name": m.name, "pbrMetallicRoughness": {
                "baseColorFactor": list(m.color), "metallicFactor": m.metallic,
                "roughnessFactor": m.roughness}})
            self._materials[m.name] = len(self.doc["materials"]) - 1
        return self._materials[m.name]

    def add_mesh(self, name: str, primitives: list[Primitive], materials: dict[str, Material],
                 target_names: list[str]) -> int:
        """Add a mesh with its morph targets (names in ``mesh.extras.targetNames``); its index."""
        prims = []
        for p in primitives:
            prim = {"attributes": {
                "POSITION": self.accessor(p.positions, "VEC3", _ARRAY_BUFFER, bounds=True),
                "NORMAL": self.accessor(p.normals, "VEC3", _ARRAY_BUFFER)},
                "indices": self.accessor(p.indices.reshape(-1).astype(np.uint32), "SCALAR",
                                         _ELEMENT_ARRAY_BUFFER),
                "material": self.material(materials[p.material]), "mode": 4}
            if p.target_positions:
                prim["targets"] = [{"POSITION": self.sparse_vec3(dp, bounds=True),
                                    "NORMAL": self.sparse_vec3(dn)}
                                   for dp, dn in zip(p.target_positions, p.target_normals, strict=True)]
            prims.append(prim)
        mesh = {"name": name, "primitives": prims}
        if target_names:
            mesh["weights"] = [0.0] * len(target_names)
            mesh["extras"] = {"targetNames": list(target_names)}
        self.doc["meshes"].append(mesh)
        return len(self.doc["meshes"]) - 1

    def node(self, name: str, mesh: int | None = None, translation=None,
             parent: int | None = None) -> int:
        """Add a node (a child of ``parent``, else a root of the scene); its index."""
        node: dict = {"name": name}
        if mesh is not None:
            node["mesh"] = mesh
        if translation is not None and np.any(translation):
            node["translation"] = [float(x) for x in translation]
        self.doc["nodes"].append(node)
        index = len(self.doc["nodes"]) - 1
        if parent is None:
            self.doc["scenes"][0]["nodes"].append(index)
        else:
            self.doc["nodes"][parent].setdefault("children", []).append(index)
        return index

    def mesh(self, name: str, primitives: list[Primitive], materials: dict[str, Material],
             target_names: list[str]) -> int:
        """Add a mesh and a root node of the same name drawing it; the node's index."""
        return self.node(name, self.add_mesh(name, primitives, materials, target_names))

    def animation(self, name: str, channels: list[tuple[int, str, np.ndarray, np.ndarray, str]],
                  extras: dict | None = None) -> None:
        """An animation of (node, path, times, values, interpolation) channels: path "weights"
        (values keys x targets, or keys x 3 x targets for CUBICSPLINE), "rotation" (keys x 4
        quaternions x, y, z, w) or "translation" (keys x 3)."""
        anim: dict = {"name": name, "samplers": [], "channels": []}
        for node, path, times, values, interpolation in channels:
            anim["samplers"].append({
                "input": self.accessor(np.asarray(times, dtype=np.float32), "SCALAR", bounds=True),
                "output": (self.accessor(np.asarray(values, dtype=np.float32).reshape(-1), "SCALAR")
                           if path == "weights" else
                           self.accessor(np.asarray(values, dtype=np.float32),
                                         "VEC4" if path == "rotation" else "VEC3")),
                "interpolation": interpolation})
            anim["channels"].append({"sampler": len(anim["samplers"]) - 1,
                                     "target": {"node": node, "path": path}})
        if extras:
            anim["extras"] = extras
        self.doc.setdefault("animations", []).append(anim)

    def weights_animation(self, name: str, node: int, times: np.ndarray, values: np.ndarray,
                          interpolation: str = "CUBICSPLINE", extras: dict | None = None) -> None:
        """A morph-weights animation: ``values`` is (keys x targets) for LINEAR, or
        (keys x 3 x targets) holding in-tangent, value, out-tangent for CUBICSPLINE."""
        self.animation(name, [(node, "weights", times, values, interpolation)], extras)

    def glb(self) -> bytes:
        """The GLB bytes: header, JSON chunk (space padded), BIN chunk (zero padded)."""
        while len(self.bin) % 4:
            self.bin.append(0)
        self.doc["buffers"] = [{"byteLength": len(self.bin)}]
        doc = {k: v for k, v in self.doc.items() if v != []}
        text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
        text += b" " * (-len(text) % 4)
        total = 12 + 8 + len(text) + 8 + len(self.bin)
        return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(text), b"JSON")
                + text + struct.pack("<I4s", len(self.bin), b"BIN\0") + bytes(self.bin))

    def write(self, path: str | Path) -> None:
        write_atomic(path, self.glb())


def read_glb(path: str | Path) -> tuple[dict, bytes]:
    """(JSON document, binary chunk) of a GLB file."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise InputError(f"cannot read file ({e.strerror})", str(path)) from None
    if len(data) < 20 or data[:4] != b"glTF":
        raise InputError("not a binary glTF (GLB) file", str(path))
    _, version, total = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise InputError(f"glTF version {version}, expected 2", str(path))
    n, kind = struct.unpack_from("<I4s", data, 12)
    if kind != b"JSON":
        raise InputError("first chunk is not JSON", str(path))
    doc = json.loads(data[20:20 + n])
    rest = 20 + n
    binary = b""
    if rest + 8 <= len(data):
        m, kind = struct.unpack_from("<I4s", data, rest)
        binary = data[rest + 8: rest + 8 + m]
    return doc, binary


def accessor_array(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """An accessor's data as a numpy array (float32 or uint32), shaped by its type."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc["type"]]
    dtype = np.float32 if acc["componentType"] == _FLOAT else np.uint32
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    arr = np.frombuffer(binary, dtype=dtype, count=acc["count"] * width, offset=start)
    return arr.reshape(acc["count"], width) if width > 1 else arr
