"""Clips into a user's avatar file: the file as it was (nodes, skins, materials, textures,
extensions, extras, its own animations) plus one morph-weight animation per clip on every node
whose mesh carries the face set, the weights retargeted (`stimuli.avatars.retarget`) and sampled at a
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
from stimuli.avatars.face import AvatarFace
from stimuli.avatars.reading import check_decodable, read_avatar
from stimuli.avatars.retarget import Retarget
from stimuli.avatars.weights import sample_times
from stimuli.export import export_clips

_FLOAT = 5126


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
        export_clips([c for _, c in clips], character, out, audio=audio)
        return None
    return export_to_avatar(clips, character, out, retarget=retarget, fps=fps)

