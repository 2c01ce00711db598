"""An avatar's face made drivable: the convention chosen for it (by default the one that shows
the most of speech on that file, measured by retarget residuals), the VRM binds, and `AvatarFace`,
which turns a clip into the file's morph target weights per mesh."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lipsync_core import rig
from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from stimuli.arkit import expression_arkit
from stimuli.avatars.conventions import conventions, detect_conventions, vrm_expressions
from stimuli.avatars.reading import avatar_meshes, read_avatar
from stimuli.avatars.retarget import (
    Retarget,
    capability_pose,
    clip_blendshape_weights,
    convention_retarget,
    pose_residual,
    retarget_weights,
)
from stimuli.character import expression_target_weights

#: The poses the default convention is chosen by (capabilities in conventions.toml): the
#: contacts a viewer reads speech by, and which faces most often lose.
SPEECH_POSES = ("lip seal (P, B, M)", "lower lip to teeth (F, V)")


def measured(gltf, meshes, found: dict) -> dict[str, float]:
    """Per capability, the retarget residual of its pose through convention ``found`` (one of
    `detect_conventions`) with the targets (or VRM expressions) this file has, over the
    blendshapes that make the capability (the lower lip's for the lip-teeth contact, the
    tongue's for its raise: a viseme's other parts do not count against it)."""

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


def speech_score(residuals: dict[str, float]) -> tuple[float, float]:
    """How little of speech a convention loses on a file (smaller is better): the residuals of
    the lip seal and the lip-teeth contact first, then of every capability; to 0.01."""
    return (round(sum(residuals[p] for p in SPEECH_POSES), 2), round(sum(residuals.values()), 2))


def choose_retarget(gltf, meshes=None, convention: str | None = None) -> tuple[Retarget, str]:
    """The retarget of ``convention`` (one the file carries), or by default of the convention
    that shows the most of speech on this file (`speech_score`: the retarget residuals of the
    lip seal and the lip-teeth contact, then of every capability, measured with the file's own
    targets), the detection order (our rig, ARKit, Oculus, VRM 1.0, VRM 0.x) breaking ties.
    No convention -> InputError."""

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


def expression_binds(gltf, kind: str) -> dict[str, list[tuple[int, int, float]]] | None:
    """For a VRM ``kind``, its expressions' morph target binds (`morph_weights` drives targets
    through them); None for conventions that drive targets by name."""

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


@dataclass
class AvatarFace:
    """An avatar read once for driving: its document, meshes, retarget, convention and (VRM)
    expression binds."""

    gltf: object
    meshes: list
    retarget: object
    kind: str
    binds: dict | None

    @classmethod
    def open(cls, path: str | Path, retarget=None) -> AvatarFace:
        """``retarget``: a `stimuli.avatars.retarget.Retarget` table, the name of a convention the file
        carries (``--convention``), or None: the convention that shows the most of speech on
        it (`choose_retarget`)."""

        return cls.of(read_avatar(path), retarget)

    @classmethod
    def of(cls, gltf, retarget=None) -> AvatarFace:
        """`open` for a document already read."""

        meshes = avatar_meshes(gltf)
        if retarget is None or isinstance(retarget, str):
            retarget, kind = choose_retarget(gltf, meshes, retarget)
        else:
            kind = "names"  # a user's table drives morph targets by name
        return cls(gltf, meshes, retarget, kind, expression_binds(gltf, kind))

    def driven(self) -> dict[int, np.ndarray]:
        """mesh index -> the morph target indices the rig's articulators drive through the
        retarget (a table's ``blink`` row is not an articulator)."""
        r = self.retarget
        ours = {s for p in rig.blendshape_table().values() for s in p.values() if s}
        names = (set(r.visemes) if r.kind == "visemes"
                 else {t for k, row in (r.table or {}).items() if k in ours for t in row})
        ones = {n: np.ones(1) for n in names}
        per_mesh = morph_weights(self.meshes, ones, self.binds, 1)
        return {k: np.flatnonzero(w[0] > 0) for k, w in per_mesh.items()}

    def morphs(self, clip: Clip, times: np.ndarray) -> tuple[dict[int, np.ndarray], np.ndarray]:
        """mesh index -> (len(times) x its morph targets) weights of ``clip`` at ``times`` (s),
        and the retarget's residual per frame; InputError when no target is the avatar's."""

        tw, residual = retarget_weights(clip_blendshape_weights(clip, times), self.retarget)
        for name, w in expression_weights(clip, times, self.kind).items():
            tw[name] = np.clip(tw.get(name, 0.0) + w, 0.0, 1.0)
        per_mesh = morph_weights(self.meshes, tw, self.binds, len(times))
        if not per_mesh:
            raise InputError(f"none of the retarget's targets ({', '.join(self.retarget.targets[:6])}, "
                             "...) is a morph target of this avatar", "--retarget")
        return per_mesh, residual


def expression_weights(clip: Clip, times: np.ndarray, kind: str) -> dict[str, np.ndarray]:
    """An expressive clip's face around the lips as an avatar's targets: ARKit's shapes (brows,
    cheeks, blinks, eye look) by name for avatars driven by name, our own head's face targets
    (`stimuli.character.FACE_CHANNELS`) and VRM's ``blink`` expression. Empty for other clips.
    Head and eye rotations are not applied to avatars (they would need the avatar's bones)."""
    if not clip.expression_channels:
        return {}
    t = np.asarray(times, dtype=float)
    if kind == "lipsync":
        return expression_target_weights(clip, t)
    if kind in ("vrm1", "vrm0"):
        return {"blink": np.clip(clip.curves["blink"](t), 0.0, 1.0)} if "blink" in clip.curves else {}

    return expression_arkit(clip, t)

