"""The kit's own heads by name: ``human`` (MakeHuman's CC0 mesh with our rig, the study's
default) and ``cartoon`` (the procedural head). Both carry the same targets, so every clip,
exporter, renderer and client plays on either."""

from __future__ import annotations

from lipsync_core.errors import InputError
from stimuli.character import Character, build_character

KINDS = ("human", "cartoon")
#: What a stimulus spec without ``character`` (and a manifest without a head) means: the head
#: every set had before the human.
LEGACY = "cartoon"


def check_kind(kind: str, source: str | None = None, where: str | None = None) -> str:
    """``kind`` if it names one of our heads, else an `InputError` listing them; for the human,
    also an error naming the make step when its CC0 data is not installed."""
    if kind not in KINDS:
        raise InputError(f"unknown character kind {kind!r}; the kinds are {', '.join(KINDS)}", source, where)
    if kind == "human":
        from stimuli.human.source import data_dir  # off start-up: 3 ms

        data_dir()
    return kind


def build_head(kind: str = "human") -> Character:
    """Our head called ``kind`` (`KINDS`)."""
    check_kind(kind)
    if kind == "cartoon":
        return build_character()
    from stimuli.human.head import build_human  # lazy: reads and refines the mesh data on first use

    return build_human()
