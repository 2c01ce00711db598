"""The clip itself: ``lipsync.clip`` JSON, every curve's Hermite keys (nothing lost)."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip, write_clip
from stimuli.exporters.base import Exporter


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    write_clip(path, clip)


EXPORTERS = (Exporter("clip", (".clip.json", ".json"), _write, "the clip (lipsync.clip JSON)"),)
