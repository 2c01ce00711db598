"""A clip as a user's avatar plays it: the avatar's morph target weights, sampled at a fixed
rate (``lipsync.avatar-weights`` JSON). The stimulus set writes one per phrase and method; the
study client and the editor play them (linear between samples), and the set's video renders
the same numbers, so a participant sees what the video shows. The retarget runs here only
(Python), never again in the browser: a viseme fit has no closed form to repeat there.

Document (version 1)::

    {"format": "lipsync.avatar-weights", "version": 1, "fps": 60.0, "duration": 1.8,
     "frames": 109,
     "meshes": [{"mesh": 0, "targets": [0, 3, ...], "weights": [[...], ...]}]}

``mesh`` is the glTF mesh index, ``targets`` the morph target indices it drives, and
``weights`` one row per frame (frame k at k / fps, the last at ``duration``), one column per
listed target, fractions 0-1 rounded to 1e-6. No method name and no solver notes: a trial's
file tells nothing of its condition.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lipsync_core.clip import Clip
from lipsync_core.errors import InputError

FORMAT = "lipsync.avatar-weights"
#: Samples per second: every frame of a 30 or 60 fps video lands on a sample.
FPS = 60.0
DECIMALS = 6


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
        """``retarget``: a `stimuli.retarget.Retarget` table, the name of a convention the file
        carries (``--convention``), or None: the convention that shows the most of speech on
        it (`choose_retarget`)."""
        from stimuli.avatar import read_avatar

        return cls.of(read_avatar(path), retarget)

    @classmethod
    def of(cls, gltf, retarget=None) -> AvatarFace:
        """`open` for a document already read."""
        from stimuli.avatar import avatar_meshes
        from stimuli.avatar_export import choose_retarget, expression_binds

        meshes = avatar_meshes(gltf)
        if retarget is None or isinstance(retarget, str):
            retarget, kind = choose_retarget(gltf, meshes, retarget)
        else:
            kind = "names"  # a user's table drives morph targets by name
        return cls(gltf, meshes, retarget, kind, expression_binds(gltf, kind))

    def driven(self) -> dict[int, np.ndarray]:
        """mesh index -> the morph target indices the rig's articulators drive through the
        retarget (a table's ``blink`` row is not an articulator)."""
        from lipsync_core import rig
        from stimuli.avatar_export import morph_weights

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
        from stimuli.avatar_export import morph_weights
        from stimuli.retarget import clip_blendshape_weights, retarget_weights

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
        from stimuli.character import expression_target_weights

        return expression_target_weights(clip, t)
    if kind in ("vrm1", "vrm0"):
        return {"blink": np.clip(clip.curves["blink"](t), 0.0, 1.0)} if "blink" in clip.curves else {}
    from stimuli.arkit import expression_arkit

    return expression_arkit(clip, t)


def sample_times(duration: float, fps: float) -> np.ndarray:
    """Frame times k / fps from 0, the last one at ``duration`` (s)."""
    times = np.arange(0.0, duration + 0.5 / fps, 1.0 / fps)
    if len(times) > 1:
        times[-1] = min(times[-1], duration)
    return times


def weights_document(clip: Clip, face: AvatarFace, fps: float = FPS) -> dict:
    """The ``lipsync.avatar-weights`` document of ``clip`` on ``face``."""
    times = sample_times(clip.duration, fps)
    per_mesh, _ = face.morphs(clip, times)
    meshes = []
    for index in sorted(per_mesh):
        w = per_mesh[index]
        used = np.flatnonzero(np.any(w > 0, axis=0))  # a target never driven need not be sent
        if not used.size:
            continue
        meshes.append({"mesh": int(index), "targets": used.tolist(),
                       "weights": np.round(w[:, used], DECIMALS).tolist()})
    return {"format": FORMAT, "version": 1, "fps": float(fps), "duration": float(clip.duration),
            "frames": len(times), "meshes": meshes}


def check_document(doc: dict, source: str = "weights") -> dict:
    """``doc`` if it is a well-formed weights document; InputError naming the field if not."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("version") != 1:
        raise InputError(f'expected format "{FORMAT}", version 1', source, "format")
    fps, frames = doc.get("fps"), doc.get("frames")
    if not isinstance(fps, int | float) or not fps > 0:
        raise InputError(f"fps must be a positive number, got {fps!r}", source, "fps")
    if not isinstance(frames, int) or frames < 1:
        raise InputError(f"frames must be a positive integer, got {frames!r}", source, "frames")
    for i, m in enumerate(doc.get("meshes") or []):
        w = np.asarray(m.get("weights"), dtype=float)
        if w.shape != (frames, len(m.get("targets", []))):
            raise InputError(f"expected {frames} rows of {len(m.get('targets', []))} weights, got "
                             f"shape {w.shape}", source, f"meshes[{i}].weights")
    return doc


def weights_at(doc: dict, t: float) -> dict[int, dict[int, float]]:
    """mesh index -> {morph target index: weight} at ``t`` (s): linear between the samples,
    held outside them (the study client's rule, `study_app/web/client/avatar.js`)."""
    fps, frames = float(doc["fps"]), int(doc["frames"])
    x = min(max(t * fps, 0.0), frames - 1.0)
    k = min(int(np.floor(x)), frames - 1)
    k1 = min(k + 1, frames - 1)
    s = x - k
    out: dict[int, dict[int, float]] = {}
    for m in doc["meshes"]:
        row, row1 = m["weights"][k], m["weights"][k1]
        out[m["mesh"]] = {j: (1 - s) * a + s * b for j, a, b in zip(m["targets"], row, row1, strict=True)}
    return out
