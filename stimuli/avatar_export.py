"""Clips into a user's avatar file: the file as it was (nodes, skins, materials, textures,
extensions, extras, its own animations) plus one morph-weight animation per clip on every node
whose mesh carries the face set, the weights retargeted (`stimuli.retarget`) and sampled at a
fixed rate (LINEAR keys: a viseme fit has no closed-form spline)."""

from __future__ import annotations

import os
import struct
import tempfile
from pathlib import Path

import numpy as np

from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from lipsync_core.fileio import usual_mode
from stimuli.avatar import check_decodable, conventions, detect_conventions, read_avatar
from stimuli.retarget import Retarget, arkit_retarget, own_retarget, pose_residual, viseme_retarget

_FLOAT = 5126


#: The poses the default convention is chosen by (capabilities in avatar_conventions.toml): the
#: contacts a viewer reads speech by, and which faces most often lose.
SPEECH_POSES = ("lip seal (P, B, M)", "lower lip to teeth (F, V)")


def convention_retarget(kind: str) -> Retarget:
    """The retarget of convention ``kind`` (lipsync, arkit, oculus, vrm1, vrm0)."""
    c = conventions()["conventions"]
    if kind == "lipsync":
        return own_retarget()
    if kind == "arkit":
        return arkit_retarget()
    if kind == "oculus":
        return viseme_retarget(c["oculus"]["targets"], "oculus")
    return viseme_retarget(dict(c[kind]["expressions"]), kind)


def capability_pose(name: str) -> dict[str, float]:
    """Our blendshape weights of a capability (its first viseme's full pose; where it has none,
    its blendshapes at full weight)."""
    from stimuli.sample_avatars import viseme_pose

    need = conventions()["capabilities"][name]
    return viseme_pose(need["visemes"][0]) if need["visemes"] else {b: 1.0 for b in need["blendshapes"]}


def measured(gltf, meshes, found: dict) -> dict[str, float]:
    """Per capability, the retarget residual of its pose through convention ``found`` (one of
    `detect_conventions`) with the targets (or VRM expressions) this file has, over the
    blendshapes that make the capability (the lower lip's for the lip-teeth contact, the
    tongue's for its raise: a viseme's other parts do not count against it)."""
    from stimuli.avatar import vrm_expressions

    kind = found["convention"]
    if kind in ("vrm1", "vrm0"):
        present = {k.lower() for k, binds in vrm_expressions(gltf, kind).items() if binds}
    else:
        on = set(found["meshes"])
        present = {t.lower() for m in meshes if m.name in on for t in m.targets}
    r = convention_retarget(kind)
    caps = conventions()["capabilities"]
    return {name: round(pose_residual(r, capability_pose(name), present, caps[name]["blendshapes"]), 3)
            for name in caps}


def choose_retarget(gltf, meshes=None, convention: str | None = None) -> tuple[Retarget, str]:
    """The retarget of ``convention`` (one the file carries), or by default of the convention
    that shows the most of speech on this file (`speech_score`: the retarget residuals of the
    lip seal and the lip-teeth contact, then of every capability, measured with the file's own
    targets), the detection order (our rig, ARKit, Oculus, VRM 1.0, VRM 0.x) breaking ties.
    No convention -> InputError."""
    from stimuli.avatar import avatar_meshes

    meshes = meshes if meshes is not None else avatar_meshes(gltf)
    found = detect_conventions(gltf, meshes)
    if not found:
        raise InputError("no face set lipsync can drive (`lipsync character inspect` tells what the "
                         "file holds; give --retarget TABLE.toml for other names)", "--character")
    if convention is not None:
        kinds = [d["convention"] for d in found]
        if convention not in kinds:
            raise InputError(f"the avatar has no {convention} face set (it has: {', '.join(kinds)})",
                             "--convention")
        return convention_retarget(convention), convention
    kind = found[0]["convention"] if len(found) == 1 else \
        min(found, key=lambda d: speech_score(measured(gltf, meshes, d)))["convention"]  # first of ties
    return convention_retarget(kind), kind


#: A capability whose pose comes through with a residual at most this (our blendshape weights)
#: is shown; above it the face loses it.
SHOWN_BELOW = 0.15


def measure_speech(report: dict, path) -> dict:
    """An `inspect_avatar` report with, per convention, what it really shows on this file: each
    capability's retarget residual (``measured``), ``can_show`` / ``cannot_show`` from them, and
    the convention export, render, the study and the editor drive by default."""
    from stimuli.avatar import avatar_meshes, read_avatar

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


def speech_score(residuals: dict[str, float]) -> tuple[float, float]:
    """How little of speech a convention loses on a file (smaller is better): the residuals of
    the lip seal and the lip-teeth contact first, then of every capability; to 0.01."""
    return (round(sum(residuals[p] for p in SPEECH_POSES), 2), round(sum(residuals.values()), 2))


def expression_binds(gltf, kind: str) -> dict[str, list[tuple[int, int, float]]] | None:
    """For a VRM ``kind``, its expressions' morph target binds (`morph_weights` drives targets
    through them); None for conventions that drive targets by name."""
    from stimuli.avatar import vrm_expressions

    return vrm_expressions(gltf, kind) if kind in ("vrm1", "vrm0") else None


def morph_weights(meshes, target_weights: dict[str, np.ndarray], binds, frames: int
                  ) -> dict[int, np.ndarray]:
    """mesh index -> (frames x its morph targets) from the retarget's named weights: by morph
    target name (case-insensitive), or through ``binds`` (`expression_binds`) for VRM."""
    out: dict[int, np.ndarray] = {}
    if binds is not None:
        for expr, to_targets in binds.items():
            if expr not in target_weights:
                continue
            for mesh, index, weight in to_targets:
                if mesh < len(meshes) and index < len(meshes[mesh].targets):
                    m = out.setdefault(mesh, np.zeros((frames, len(meshes[mesh].targets))))
                    m[:, index] += weight * target_weights[expr]
    else:
        lower = {k.lower(): v for k, v in target_weights.items()}
        for m in meshes:
            cols = [lower.get(name.lower()) for name in m.targets]
            if sum(c is not None for c in cols) == 0:
                continue
            out[m.index] = np.stack([c if c is not None else np.zeros(frames) for c in cols], axis=1)
    return {k: np.clip(v, 0.0, 1.0) for k, v in out.items()}


def _append(blob: bytearray, gltf, data: bytes) -> int:
    from pygltflib import BufferView

    while len(blob) % 4:
        blob.append(0)
    gltf.bufferViews.append(BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data)))
    blob.extend(data)
    return len(gltf.bufferViews) - 1


def _accessor(blob: bytearray, gltf, values: np.ndarray, bounds: bool = False) -> int:
    from pygltflib import Accessor

    arr = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
    acc = Accessor(bufferView=_append(blob, gltf, arr.tobytes()), componentType=_FLOAT,
                   count=int(arr.size), type="SCALAR")
    if bounds:
        acc.min, acc.max = [float(arr.min())], [float(arr.max())]
    gltf.accessors.append(acc)
    return len(gltf.accessors) - 1


def export_to_avatar(clips: list[tuple[str, Clip]], avatar: str | Path, out: str | Path,
                     retarget: Retarget | None = None, fps: float = 60.0) -> dict:
    """Write ``avatar`` plus one animation per (name, clip) to ``out`` (GLB or VRM, atomically).
    Returns a summary: the convention used, the meshes and nodes animated, and per clip the
    median and largest retarget residual (our blendshape weights)."""
    from pygltflib import Animation, AnimationChannel, AnimationChannelTarget, AnimationSampler

    from stimuli.avatar_weights import AvatarFace, sample_times

    if not (fps > 0 and np.isfinite(fps)):
        raise InputError(f"frame rate {fps} must be a positive number", "--fps")
    gltf = read_avatar(avatar)
    check_decodable(gltf, avatar, writing=True)
    if not str(avatar).lower().endswith((".glb", ".vrm")) and gltf.buffers and gltf.buffers[0].uri:
        raise InputError("export writes into a binary avatar (.glb or .vrm); convert a .gltf with "
                         "external buffers first (e.g. `npx @gltf-transform/cli copy in.gltf out.glb`)",
                         str(avatar))
    face = AvatarFace.of(gltf, retarget)
    meshes, retarget, kind = face.meshes, face.retarget, face.kind
    blob = bytearray(gltf.binary_blob() or b"")
    if not gltf.buffers:
        from pygltflib import Buffer

        gltf.buffers.append(Buffer(byteLength=0))
    summary = {"convention": kind, "retarget": retarget.source, "clips": []}
    animated: set[int] = set()
    for name, clip in clips:
        times = sample_times(clip.duration, fps)
        per_mesh, residual = face.morphs(clip, times)
        t_acc = _accessor(blob, gltf, times, bounds=True)
        samplers, channels = [], []
        for mesh_index, w in per_mesh.items():
            out_acc = _accessor(blob, gltf, w)
            for node in meshes[mesh_index].nodes:
                samplers.append(AnimationSampler(input=t_acc, output=out_acc, interpolation="LINEAR"))
                channels.append(AnimationChannel(sampler=len(samplers) - 1,
                                                 target=AnimationChannelTarget(node=node, path="weights")))
                animated.add(node)
        gltf.animations.append(Animation(name=name, samplers=samplers, channels=channels,
                                         extras={"method": clip.method, "duration": clip.duration,
                                                 "retarget": retarget.source, "fps": fps}))
        summary["clips"].append({"name": name, "frames": len(times),
                                 "residual_median": float(np.median(residual)),
                                 "residual_max": float(residual.max())})
    summary["nodes"] = sorted(animated)
    for acc in gltf.accessors:  # pygltflib writes its default byteOffset 0 even without a view
        if acc.bufferView is None:
            acc.byteOffset = None
    while len(blob) % 4:
        blob.append(0)
    gltf.buffers[0].byteLength = len(blob)
    gltf.set_binary_blob(bytes(blob))
    out = Path(out)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".glb", dir=out.parent or ".")
    os.close(fd)
    try:
        gltf.save_binary(tmp)
        with open(tmp, "rb") as f:
            if struct.unpack("<4s", f.read(4))[0] != b"glTF":
                raise RuntimeError("pygltflib wrote no GLB")
        usual_mode(tmp)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return summary


def is_own_head(path: str | Path) -> bool:
    """True for a glb `lipsync character` wrote (our rig's names, exact cubic keys)."""
    extras = read_avatar(path).extras or {}
    return isinstance(extras, dict) and extras.get("generator") == "lipsync character"


def export_to_character(clips: list[tuple[str, Clip]], character: str | Path, out: str | Path,
                        retarget: Retarget | None = None, fps: float = 60.0,
                        audio: str | None = None) -> dict | None:
    """Clips into a character file: our head gets the exact cubic keys (`stimuli.export`,
    ``audio`` named in the animations), any other avatar (or any table) the retargeted weights
    (`export_to_avatar`, whose summary is returned)."""
    if retarget is None and is_own_head(character):
        from stimuli.export import export_clips

        export_clips([c for _, c in clips], character, out, audio=audio)
        return None
    return export_to_avatar(clips, character, out, retarget=retarget, fps=fps)
