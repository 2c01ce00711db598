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

import numpy as np

from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from stimuli.avatars.face import AvatarFace

FORMAT = "lipsync.avatar-weights"


#: Samples per second: every frame of a 30 or 60 fps video lands on a sample.
FPS = 60.0


DECIMALS = 6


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
    held outside them (the study client's rule, `study_app/web/shared/avatar.js`)."""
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

