"""The clip sampled at a frame rate as CSV: time, the nine parameters and the blendshape weights."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip, write_clip
from stimuli.exporters.base import Exporter


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    write_clip(path, clip, ctx.get("fps", 60.0), weights=True)


EXPORTERS = (Exporter("csv", (".csv",), _write, "the clip sampled at fps, with blendshape weights",
                      options={"fps": "frames per second (default 60)"},
                      loses="the curves between frames (sampled at fps)"),)
