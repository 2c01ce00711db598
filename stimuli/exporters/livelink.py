"""Unreal's Live Link Face CSV: ARKit's 52 blendshapes at a frame rate (`stimuli.arkit`)."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip
from lipsync_core.fileio import write_atomic
from stimuli.arkit import livelink_csv
from stimuli.exporters.base import Exporter


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    write_atomic(path, livelink_csv(clip, ctx.get("fps", 60.0)))


EXPORTERS = (Exporter("livelink", (".livelink.csv", ".csv"), _write, "Live Link Face CSV (ARKit's 52 at fps)",
                      options={"fps": "frames per second (default 60)"},
                      loses="the tongue and jaw retraction (ARKit has no shape for them)"),)
