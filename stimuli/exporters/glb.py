"""The character (our head, or the user's avatar) with the clip as an animation: our head gets the
exact cubic keys, any other avatar the retargeted weights (`stimuli.avatars.export`)."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip
from stimuli.avatars.export import export_to_character
from stimuli.exporters.base import Exporter


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    # ``clips``: several (name, clip) animations in one file, as `lipsync export` writes them
    clips = ctx.get("clips") or [(ctx.get("name", clip.method), clip)]
    ctx["summary"] = export_to_character(clips, ctx["character"], path, retarget=ctx.get("retarget"),
                                         fps=ctx.get("fps", 60.0), audio=ctx.get("audio_name"))


EXPORTERS = (Exporter("glb", (".glb", ".vrm"), _write, "the character with the clip as an animation",
                      needs=("character",),
                      options={"retarget": "a lipsync.retarget table or a convention",
                               "audio_name": "the recording the animation plays with"}),)
