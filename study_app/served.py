"""What a participant's page receives for a stimulus, blinded by construction.

A clip as the solver writes it tells its method by its shape alone (the baseline keys every
parameter at the same instants, and so has more keys and more bytes), and so would an avatar
weights file (it lists only the targets its method drove). The page gets neither: every
stimulus of a set is served as the same frames (little-endian float32, one row per frame at
`FPS`, one column per channel of the set's `Layout`), so a phrase's methods differ in the
numbers only, never in size, fields, channels or key times. Frame k is at k / FPS s; a
phrase has one frame count for all its methods (from its audio and its longest clip).
"""

from __future__ import annotations

import json
import wave
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lipsync_core import rig
from lipsync_core.clip import Clip, read_clip
from lipsync_core.curves import evaluate, sample_times

#: Frames per second of what is served: every frame of a 30, 60 or 90 Hz display lands on or
#: between two samples 17 ms apart (the avatar weights' own rate).
FPS = 60.0


@dataclass(frozen=True)
class Layout:
    """The columns of every served stimulus of a set: for our head, clip channel names (rig
    parameters first, in the rig's order, then expression channels); for an avatar,
    ``[mesh, morph target]`` pairs (glTF indices)."""

    kind: str  # "head" | "avatar"
    channels: tuple
    fps: float = FPS

    def to_json(self) -> dict:
        return {"format": "lipsync.frames", "version": 1, "kind": self.kind, "fps": self.fps,
                "dtype": "float32le", "channels": [list(c) if isinstance(c, tuple) else c
                                                    for c in self.channels]}


def audio_seconds(path: str | Path) -> float:
    with wave.open(str(path)) as w:
        return w.getnframes() / w.getframerate()


def head_layout(clips: list[Clip]) -> Layout:
    names = set().union(*(c.curves for c in clips))
    first = [n for n in rig.PARAMETERS if n in names]
    return Layout("head", tuple(first + sorted(names - set(first))))


def avatar_layout(docs: list[dict]) -> Layout:
    pairs = {(m["mesh"], t) for d in docs for m in d["meshes"] for t in m["targets"]}
    return Layout("avatar", tuple(sorted(pairs)))


def frame_count(seconds: float, fps: float = FPS) -> int:
    return len(sample_times(seconds, fps))


def head_frames(clip: Clip, layout: Layout, frames: int) -> bytes:
    """``clip`` sampled on ``layout``'s channels (a channel it lacks is 0: the rest pose),
    ``frames`` rows; a clip shorter than that holds its last value."""
    times = np.arange(frames) / layout.fps
    out = np.zeros((frames, len(layout.channels)), dtype="<f4")
    for j, name in enumerate(layout.channels):
        if name in clip.curves:
            out[:, j] = evaluate(clip.curves[name], times)
    return out.tobytes()


def avatar_frames(doc: dict, layout: Layout, frames: int) -> bytes:
    """A ``lipsync.avatar-weights`` document resampled (linear, held at its ends, as the
    client plays it) onto ``layout``'s columns and ``frames`` rows at ``layout.fps``."""
    times = np.arange(frames) / layout.fps
    src = np.arange(int(doc["frames"])) / float(doc["fps"])
    column = {pair: j for j, pair in enumerate(layout.channels)}
    out = np.zeros((frames, len(layout.channels)), dtype="<f4")
    for m in doc["meshes"]:
        w = np.asarray(m["weights"], dtype=float).reshape(len(src), len(m["targets"]))
        for i, target in enumerate(m["targets"]):
            out[:, column[(m["mesh"], target)]] = np.interp(times, src, w[:, i])
    return out.tobytes()


class Served:
    """Every stimulus of a set as the participant's page receives it: frames on one `Layout`,
    and each phrase's one audio file, read once at start so that every answer takes the same
    path and time whatever the method."""

    def __init__(self, stimuli: Path, manifest: dict):
        avatar = (manifest.get("character") or {}).get("kind") == "avatar"
        self.frames: dict[tuple[str, str], bytes] = {}
        self.audio: dict[str, bytes] = {}
        docs = {(ph["id"], m): json.loads((stimuli / f["weights"]).read_text()) if avatar
                else read_clip(stimuli / f["clip"])
                for ph in manifest["phrases"] for m, f in ph["methods"].items()}
        self.layout = (avatar_layout if avatar else head_layout)(list(docs.values()))
        listeners = [] if avatar else [d.meta.get("expressive", {}).get("listener") for d in docs.values()]
        # where an expressive clip's gaze was aimed (the client re-aims it at the participant):
        # one for the set, the spec's
        self.listener = next((x for x in listeners if x), None)
        self.practice_method: dict[str, str] = {}
        for ph in manifest["phrases"]:
            self.audio[ph["id"]] = (stimuli / ph["audio"]).read_bytes()
            seconds = max([audio_seconds(stimuli / ph["audio"])] + [
                float(d["duration"]) if avatar else d.duration
                for (pid, _), d in docs.items() if pid == ph["id"]])
            n = frame_count(seconds, self.layout.fps)
            for m in ph["methods"]:
                doc = docs[(ph["id"], m)]
                self.frames[(ph["id"], m)] = (avatar_frames(doc, self.layout, n) if avatar
                                              else head_frames(doc, self.layout, n))
            if ph.get("practice"):  # the practice trial shows the first method, as the export records
                self.practice_method[ph["id"]] = next(iter(ph["methods"]))

    def of(self, phrase: str, method: str | None) -> tuple[bytes, bytes] | None:
        """(frames, audio) of ``phrase`` by ``method`` (None: the practice's), or None."""
        method = self.practice_method.get(phrase) if method is None else method
        frames = self.frames.get((phrase, method))
        return None if frames is None else (frames, self.audio[phrase])
