"""`lipsync character inspect`: a report on an avatar file (meshes, skins, extensions, detected
conventions, the Khronos validator's counts) and, per convention, what it really shows there."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from stimuli.avatars.conventions import detect_conventions
from stimuli.avatars.face import measured, speech_score
from stimuli.avatars.reading import CONVERT_HINT, UNDECODABLE, avatar_meshes, read_avatar
from stimuli.validate import validate_gltf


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


#: A capability whose pose comes through with a residual at most this (our blendshape weights)
#: is shown; above it the face loses it.
SHOWN_BELOW = 0.15


def measure_speech(report: dict, path) -> dict:
    """An `inspect_avatar` report with, per convention, what it really shows on this file: each
    capability's retarget residual (``measured``), ``can_show`` / ``cannot_show`` from them, and
    the convention export, render, the study and the editor drive by default."""

    if not report["conventions"]:
        return report
    gltf = read_avatar(path)
    meshes = avatar_meshes(gltf)
    for d in report["conventions"]:
        d["measured"] = measured(gltf, meshes, d)
        d["can_show"] = [c for c, r in d["measured"].items() if r <= SHOWN_BELOW]
        d["cannot_show"] = [c for c, r in d["measured"].items() if r > SHOWN_BELOW]
    best = min(report["conventions"], key=lambda d: speech_score(d["measured"]))
    report["default_convention"] = best["convention"]
    return report

