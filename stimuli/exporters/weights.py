"""A user's avatar's own morph target weights at 60 samples a second (``lipsync.avatar-weights``:
what a stimulus set on the avatar holds per stimulus and the study client plays)."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip
from lipsync_core.fileio import write_json
from stimuli.avatars.weights import weights_document
from stimuli.exporters.base import Exporter


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    write_json(path, weights_document(clip, ctx["face"]))


EXPORTERS = (Exporter("weights", (".weights.json",), _write, "a user's avatar's morph weights at 60 fps",
                      needs=("face",)),)
