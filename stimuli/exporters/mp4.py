"""A video of the character saying the line (H.264 + AAC, exactly as long as the audio)."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip
from stimuli.exporters.base import Exporter


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    from stimuli.video import parse_size, render_video  # off start-up: 46 ms

    size = parse_size(ctx["size"]) if isinstance(ctx["size"], str) else ctx["size"]
    render_video(clip, ctx["wav"], path, size, ctx.get("video_fps", 30.0), msaa=ctx.get("msaa", 0),
                 character=ctx.get("head"), avatar=ctx.get("avatar"), retarget=ctx.get("retarget"),
                 morphs=ctx.get("morphs"))


EXPORTERS = (Exporter("mp4", (".mp4",), _write, "a video of the character saying the line",
                      needs=("wav", "size")),)
