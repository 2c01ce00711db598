"""Which face conventions a file carries and what of speech each can show (`conventions.toml`):
our own rig, ARKit's 52 blendshapes, the Oculus visemes, VRM 1.0 and VRM 0.x expressions."""

from __future__ import annotations

import tomllib
from functools import lru_cache
from importlib import resources

from lipsync_core import rig
from stimuli import arkit
from stimuli.avatars.reading import AvatarMesh, avatar_meshes


@lru_cache(maxsize=1)
def conventions() -> dict:
    return tomllib.loads(resources.files("stimuli.avatars").joinpath("conventions.toml").read_text())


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

