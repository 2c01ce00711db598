"""Moho / OpenToonz switch data (``.dat``): the first line ``MohoSwitch1``, then one line per
switch, ``FRAME NAME``, frames counted from 1 at a frame rate, names from Preston Blair's set
through `stimuli/moho_phonemes.toml`. Built on the tags: every P/B/M switches to MBP for its
sound."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from lipsync_core.fileio import write_atomic
from lipsync_core.tags import TagTrack
from stimuli.exporters.base import Exporter, name_for, viseme_table

HEADER = "MohoSwitch1"


TABLE = "moho_phonemes.toml"


def phoneme_table() -> dict[str, str]:
    return viseme_table(TABLE)["phonemes"]


def switches(tags: TagTrack, fps: float = 24.0) -> list[tuple[int, str]]:
    """(frame from 1, Preston Blair name) where the mouth switches; a sound shorter than a frame
    keeps its frame only if it is a P/B/M (a seal is never lost to the frame rate)."""
    table = phoneme_table()
    out: list[tuple[int, str]] = []
    for i, tag in enumerate(tags.tags):
        name = name_for(tag.viseme, table, i, TABLE)
        frame = int(round(tag.time * fps)) + 1
        if out and out[-1][0] >= frame:
            if name != "MBP" or out[-1][1] == "MBP":
                continue
            frame = out[-1][0] + 1  # the seal takes the next frame
        if out and out[-1][1] == name:
            continue
        out.append((frame, name))
    if not out or out[0][0] > 1:
        out.insert(0, (1, "rest"))
    return out


def dat(rows: list[tuple[int, str]]) -> str:
    return HEADER + "\n" + "".join(f"{frame} {name}\n" for frame, name in rows)


def read_dat(text: str, source: str = "switch.dat") -> list[tuple[int, str]]:
    """A .dat file's switches, strictly: the header, then increasing frames >= 1 with known
    names; anything else is an error naming the line."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise InputError(f"expected the first line {HEADER}", source, "line 1")
    names = set(phoneme_table().values())
    rows: list[tuple[int, str]] = []
    for n, line in enumerate(lines[1:], 2):
        parts = line.split()
        if len(parts) != 2 or not parts[0].isdigit() or parts[1] not in names:
            raise InputError(f"expected 'FRAME NAME' (a name of {', '.join(sorted(names))}), got {line!r}",
                             source, f"line {n}")
        frame = int(parts[0])
        if frame < 1 or (rows and frame <= rows[-1][0]):
            raise InputError(f"frames must increase from 1, got {frame}", source, f"line {n}")
        rows.append((frame, parts[1]))
    return rows


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    write_atomic(path, dat(switches(ctx["tags"], ctx.get("fps", 24.0))))


EXPORTERS = (Exporter("moho-dat", (".dat",), _write, "Moho / OpenToonz switch data (Preston Blair's set)",
                      needs=("tags",), options={"fps": "the project's frames per second (default 24)"},
                      loses="the tongue, the jaw apart from the lips and timing finer than a frame"),)
