"""Users' avatars (glTF 2.0 / GLB / VRM): what a file holds, and which face convention can
drive it (`avatar_conventions.toml`). Read with pygltflib: the document, accessors, skins and
extensions, not a second hand-written parser."""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError
from stimuli import arkit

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


@lru_cache(maxsize=1)
def conventions() -> dict:
    return tomllib.loads(resources.files("stimuli").joinpath("avatar_conventions.toml").read_text())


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


def _lower(names) -> set[str]:
    return {n.lower() for n in names}


def _capabilities(blendshapes: set[str], visemes: set[str]) -> tuple[list[str], list[str]]:
    can, cannot = [], []
    for name, need in conventions()["capabilities"].items():
        ok = (need["blendshapes"] and all(b in blendshapes for b in need["blendshapes"])) or \
             any(v in visemes for v in need["visemes"])
        (can if ok else cannot).append(name)
    return can, cannot


def _own(meshes: list[AvatarMesh]) -> dict | None:
    from lipsync_core import rig

    c = conventions()["conventions"]["lipsync"]
    ours = _lower(rig.BLENDSHAPES)
    on = [m for m in meshes if len(_lower(m.targets) & ours) >= c["detect_min"]]
    if not on:
        return None
    have = set().union(*(_lower(m.targets) for m in on)) & ours
    can, cannot = _capabilities(have, set())
    return {"convention": "lipsync", "label": c["label"], "meshes": [m.name for m in on],
            "found": len(have), "of": len(ours),
            "missing": sorted(b for b in rig.BLENDSHAPES if b not in have),
            "can_show": can, "cannot_show": cannot}


def _arkit(meshes: list[AvatarMesh]) -> dict | None:
    c = conventions()["conventions"]["arkit"]
    mouth = _lower(c["mouth_and_jaw"])
    on = [m for m in meshes if len(_lower(m.targets) & mouth) >= c["detect_min"]]
    if not on:
        return None
    have = set().union(*(_lower(m.targets) for m in on))
    table = arkit.table()
    ours = {b for b, targets in table["map"].items() if all(t.lower() in have for t in targets)}
    missing = sorted(n for n in table["arkit"] if n.lower() not in have)
    can, cannot = _capabilities(ours, set())
    return {"convention": "arkit", "label": c["label"], "meshes": [m.name for m in on],
            "found": len(table["arkit"]) - len(missing), "of": len(table["arkit"]),
            "missing": missing, "can_show": can, "cannot_show": cannot}


def _oculus(meshes: list[AvatarMesh]) -> dict | None:
    c = conventions()["conventions"]["oculus"]
    names = {k.lower(): v for k, v in c["targets"].items()}
    on = [m for m in meshes if len(_lower(m.targets) & set(names)) >= c["detect_min"]]
    if not on:
        return None
    have = set().union(*(_lower(m.targets) for m in on)) & set(names)
    can, cannot = _capabilities(set(), {names[n] for n in have})
    return {"convention": "oculus", "label": c["label"], "meshes": [m.name for m in on],
            "found": len(have), "of": len(names),
            "missing": sorted(k for k in c["targets"] if k.lower() not in have),
            "can_show": can, "cannot_show": cannot}


def vrm_expressions(gltf, version: str) -> dict[str, list[tuple[int, int, float]]]:
    """Preset expression -> [(mesh index, morph target index, weight)] of a VRM 1.0 or 0.x file."""
    ext = (gltf.extensions or {})
    out: dict[str, list[tuple[int, int, float]]] = {}
    if version == "vrm1":
        for name, expr in ((ext.get("VRMC_vrm") or {}).get("expressions") or {}).get("preset", {}).items():
            binds = []
            for b in expr.get("morphTargetBinds") or []:
                node = gltf.nodes[b["node"]] if 0 <= b.get("node", -1) < len(gltf.nodes or []) else None
                if node is not None and node.mesh is not None:
                    binds.append((node.mesh, int(b["index"]), float(b.get("weight", 1.0))))
            out[name] = binds
    else:
        groups = ((ext.get("VRM") or {}).get("blendShapeMaster") or {}).get("blendShapeGroups") or []
        for g in groups:
            preset = str(g.get("presetName", "")).lower()
            if preset and preset != "unknown":
                # VRM 0.x weights are 0..100
                out[preset] = [(int(b["mesh"]), int(b["index"]), float(b.get("weight", 100)) / 100)
                               for b in g.get("binds") or []]
    return out


def _vrm(gltf, meshes: list[AvatarMesh], version: str) -> dict | None:
    c = conventions()["conventions"][version]
    if c["extension"] not in (gltf.extensions or {}):
        return None
    expr = vrm_expressions(gltf, version)
    vowels = {k: v for k, v in c["expressions"].items() if expr.get(k)}
    can, cannot = _capabilities(set(), set(vowels.values()))
    used = sorted({meshes[mesh].name for binds in expr.values() for mesh, _, _ in binds
                   if mesh < len(meshes)})
    return {"convention": version, "label": c["label"], "meshes": used,
            "found": len(vowels), "of": len(c["expressions"]),
            "missing": sorted(k for k in c["expressions"] if k not in vowels),
            "blink": bool(expr.get(c["blink"])), "can_show": can, "cannot_show": cannot}


def detect_conventions(gltf, meshes: list[AvatarMesh] | None = None) -> list[dict]:
    """Every face convention the file carries, each with the meshes that carry it, how much of
    it is there, and what of speech it can and cannot show."""
    meshes = meshes if meshes is not None else avatar_meshes(gltf)
    found = [_own(meshes), _arkit(meshes), _oculus(meshes),
             _vrm(gltf, meshes, "vrm1"), _vrm(gltf, meshes, "vrm0")]
    return [d for d in found if d]


def inspect_avatar(path: str | Path, validate: bool = True) -> dict:
    """A report on an avatar file: meshes (morph targets, skinning), detected conventions,
    extensions (used, required, and those we cannot decode), and the Khronos validator's
    counts. ``usable`` is False when no convention was found."""
    gltf = read_avatar(path)
    meshes = avatar_meshes(gltf)
    found = detect_conventions(gltf, meshes)
    required = list(gltf.extensionsRequired or [])
    report = {
        "file": str(path),
        "generator": gltf.asset.generator,
        "meshes": [asdict(m) for m in meshes],
        "skins": len(gltf.skins or []),
        "nodes": len(gltf.nodes or []),
        "textures": len(gltf.textures or []),
        "extensions_used": list(gltf.extensionsUsed or []),
        "extensions_required": required,
        "undecodable": {e: f"{UNDECODABLE[e]}: {CONVERT_HINT}"
                        for e in (gltf.extensionsUsed or []) if e in UNDECODABLE},
        "conventions": found,
        "usable": bool(found),
    }
    if validate:
        from stimuli.validate import validate_gltf

        try:
            issues = validate_gltf(path)["issues"]
            report["validator"] = {"errors": issues["numErrors"], "warnings": issues["numWarnings"],
                                   "first": [m["message"] for m in issues.get("messages", [])
                                             if m.get("severity") == 0][:5]}
        except RuntimeError as e:
            report["validator"] = {"not_run": str(e)}
    return report


def format_report(r: dict) -> str:
    """The report as text for a terminal."""
    lines = [f"{r['file']}  ({r['generator'] or 'unknown generator'})",
             f"  {len(r['meshes'])} meshes, {r['nodes']} nodes, {r['skins']} skins, {r['textures']} textures"]
    for m in r["meshes"]:
        lines.append(f"  mesh {m['name']}: {m['primitives']} primitives, {m['vertices']:,} vertices, "
                     f"{m['triangles']:,} triangles, {len(m['targets'])} morph targets"
                     f"{', skinned' if m['skinned'] else ''}")
    if r["extensions_used"]:
        req = r["extensions_required"]
        lines.append(f"  extensions: {', '.join(r['extensions_used'])}"
                     + (f" (required: {', '.join(req)})" if req else ""))
    for ext, why in r["undecodable"].items():
        lines.append(f"  cannot decode {ext} ({why})")
    if not r["conventions"]:
        lines.append("  no face convention found: no lipsync rig, ARKit blendshapes, Oculus visemes or "
                     "VRM expressions")
    for c in r["conventions"]:
        lines.append(f"  {c['label']}: {c['found']} of {c['of']} on {', '.join(c['meshes']) or '-'}")
        if c["missing"]:
            lines.append(f"    missing: {', '.join(c['missing'])}")
        lines.append(f"    can show: {', '.join(c['can_show']) or '-'}")
        lines.append(f"    cannot show: {', '.join(c['cannot_show']) or '-'}")
        if c.get("measured"):
            lines.append("    retarget residual on this file (0 = as our head shows it): " + ", ".join(
                f"{k} {v:.2f}" for k, v in c["measured"].items()))
    if r.get("default_convention") and len(r["conventions"]) > 1:
        lines.append(f"  driven by default: {r['default_convention']} (it shows the most of speech here; "
                     "--convention picks another)")
    v = r.get("validator")
    if v:
        lines.append(f"  glTF-Validator: {v['not_run']}" if "not_run" in v else
                     f"  glTF-Validator: {v['errors']} errors, {v['warnings']} warnings")
    return "\n".join(lines)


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
