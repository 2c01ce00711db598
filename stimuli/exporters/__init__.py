"""The exporters' table: one module per format, each declaring its name, file suffixes, what it
needs beyond the clip and what it cannot show (`base.Exporter`). The stimulus build, `lipsync
batch` and `lipsync export` all write through `export`; `lipsync export --list` prints `listing`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from stimuli.exporters import clip, glb, godot, livelink, moho, mp4, plot, rhubarb, sampled, weights
from stimuli.exporters.base import Exporter

#: Every format by name, in the order `--list` shows them.
EXPORTERS: dict[str, Exporter] = {
    e.name: e for module in (clip, sampled, livelink, glb, weights, mp4, plot, rhubarb, moho, godot)
    for e in module.EXPORTERS}


#: What a bare suffix several formats share means to `lipsync export` (as before the table).
SUFFIX_DEFAULTS = {".csv": "livelink"}


def by_suffix(path: str | Path) -> Exporter | None:
    """The format a file name asks for by its suffix (the longest that matches; a bare suffix
    several share by `SUFFIX_DEFAULTS`), or None."""
    name = Path(path).name.lower()
    found = [(len(s), s, e) for e in EXPORTERS.values() for s in e.suffixes if name.endswith(s)]
    if not found:
        return None
    longest = max(n for n, _, _ in found)
    best = [(s, e) for n, s, e in found if n == longest]
    if len(best) > 1 and best[0][0] in SUFFIX_DEFAULTS:
        return EXPORTERS[SUFFIX_DEFAULTS[best[0][0]]]
    return best[0][1]


def find(fmt: str | None, path: str | Path) -> Exporter:
    """The format named ``fmt``, or the one ``path``'s suffix names; an unknown name or suffix
    is an error listing the table."""
    if fmt is not None:
        if fmt not in EXPORTERS:
            raise InputError(f"unknown format {fmt!r} (expected one of {', '.join(EXPORTERS)})", "--format")
        return EXPORTERS[fmt]
    found = by_suffix(path)
    if found is None:
        raise InputError(f"no format for {Path(path).name!r}: give --format (one of {', '.join(EXPORTERS)})",
                         "-o")
    return found


def export(fmt: str, clip: Clip, path: str | Path, strict: bool = False, warn=None, **context) -> dict:
    """Write ``clip`` as format ``fmt`` (one of `EXPORTERS`) to ``path``; returns the context,
    with what the export reports (a retargeted glb's ``summary``). ``warn`` (a callable) is told,
    once, what the format cannot show; with ``strict`` that is an error instead."""
    if fmt not in EXPORTERS:
        raise InputError(f"unknown export {fmt!r} (expected one of {', '.join(EXPORTERS)})", "exports")
    e = EXPORTERS[fmt]
    missing = [n for n in e.needs if context.get(n) is None]
    if missing:
        raise InputError(f"{fmt} needs {', '.join(missing)}", "--" + missing[0].replace("_", "-"))
    if e.loses and (strict or warn):
        message = f"{fmt} cannot show {e.loses}"
        if strict:
            raise InputError(message + " (--strict)", "--format")
        warn(message)
    e.write(clip, Path(path), context)
    return context


def listing() -> str:
    """The table as text: name, suffixes, what it writes, what it needs, what it cannot show."""
    lines = []
    for e in EXPORTERS.values():
        needs = f"; needs {', '.join(e.needs)}" if e.needs else ""
        loses = f"\n    cannot show: {e.loses}" if e.loses else ""
        lines.append(f"{e.name:13} {' '.join(e.suffixes):28} {e.what}{needs}{loses}")
    return "\n".join(lines)


def print_loss(message: str) -> None:
    """`export`'s ``warn`` for a command line: one line on stderr."""
    print(f"lipsync export: note: {message}", file=sys.stderr)
